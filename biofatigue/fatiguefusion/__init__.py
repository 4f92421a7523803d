"""FatigueFusion motion synthesis: a non-fatigued walk and control variables -> a fatigued walk.

Not to be confused with :mod:`biofatigue.generator`, which writes synthetic DUO-GAIT datasets.
:class:`FatigueFusion` holds a run's trained models and runs the chain (see :mod:`._chain`);
:func:`load_source` reads the motion it starts from (a run trial or any OpenSim ``.mot``);
:func:`write_outputs` writes the ``.mot``, the torques, the model and the run record.
"""

from biofatigue.fatiguefusion._chain import (JOINT_TORQUE_COLUMNS, MODES, FatigueFusion, StanceBatch,
                                             SynthesisConfig, SynthesisResult, mix_kinematic, outputs_of,
                                             parse_profiles, read_schedule, write_outputs)
from biofatigue.fatiguefusion._source import Q_COLUMNS, SourceMotion, load_source, source_model

__all__ = [
    "JOINT_TORQUE_COLUMNS", "MODES", "FatigueFusion", "Q_COLUMNS", "SourceMotion", "StanceBatch",
    "SynthesisConfig", "SynthesisResult", "load_source", "mix_kinematic", "outputs_of", "parse_profiles",
    "read_schedule", "source_model", "write_outputs",
]
