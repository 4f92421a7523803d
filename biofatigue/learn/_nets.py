"""The networks (torch): surrogate ID/FD transformer, CVAE, FusionAE.

Shapes follow the project rule "time first after the batch": every sequence tensor is
``[batch, frames, channels]`` with ``frames`` = 300 (the Fatigue Tempo normalised stance).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from biofatigue.errors import ValidationError
from biofatigue.learn._config import CVAEConfig, FusionAEConfig, SurrogateConfig


def sinusoidal_encoding(n_positions: int, dim: int) -> torch.Tensor:
    """Fixed sinusoidal positional encoding (Vaswani et al. 2017), [n_positions, dim]."""
    pos = torch.arange(n_positions, dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    pe = torch.zeros(n_positions, dim)
    pe[:, 0::2] = torch.sin(pos * freq)
    pe[:, 1::2] = torch.cos(pos * freq[: dim // 2])
    return pe


def phase_channels(n_frames: int, n_harmonics: int = 4) -> torch.Tensor:
    """[n_frames, 2 * n_harmonics] sin/cos of the stance phase (tells convolutions where they are)."""
    s = torch.linspace(0.0, 1.0, n_frames)[:, None]
    k = torch.arange(1, n_harmonics + 1, dtype=torch.float32)[None, :]
    return torch.cat([torch.sin(math.pi * k * s), torch.cos(math.pi * k * s)], dim=1)


class SurrogateTransformer(nn.Module):
    """Sequence-to-sequence transformer encoder: [B, F, n_in] -> [B, F, n_out].

    Frames are grouped into tokens of ``patch_frames`` frames, embedded linearly to ``d_model``,
    given a sinusoidal positional encoding, passed through ``n_layers`` encoder blocks with
    ``n_heads`` attention heads, then a fully connected head emits each token's frames.
    """

    def __init__(self, n_in: int, n_out: int, n_frames: int, cfg: SurrogateConfig) -> None:
        super().__init__()
        if n_frames % cfg.patch_frames:
            raise ValidationError("frames per stance not divisible by patch_frames",
                                  column="patch_frames", expected=f"a divisor of {n_frames}",
                                  actual=cfg.patch_frames)
        self.n_in, self.n_out, self.n_frames, self.patch = n_in, n_out, n_frames, cfg.patch_frames
        self.n_tokens = n_frames // cfg.patch_frames
        self.embed = nn.Linear(n_in * cfg.patch_frames, cfg.d_model)
        self.register_buffer("pos", sinusoidal_encoding(self.n_tokens, cfg.d_model), persistent=False)
        layer = nn.TransformerEncoderLayer(cfg.d_model, cfg.n_heads, cfg.dim_feedforward,
                                           cfg.dropout, activation="gelu", batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, cfg.n_layers, enable_nested_tensor=False)
        self.head = nn.Sequential(
            nn.Linear(cfg.d_model, cfg.fc_hidden), nn.GELU(),
            nn.Linear(cfg.fc_hidden, cfg.fc_hidden), nn.GELU(),
            nn.Linear(cfg.fc_hidden, n_out * cfg.patch_frames),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: [B, F, n_in] -> [B, F, n_out]."""
        b = x.shape[0]
        tokens = self.embed(x.reshape(b, self.n_tokens, self.patch * self.n_in)) + self.pos
        h = self.encoder(tokens)
        return self.head(h).reshape(b, self.n_frames, self.n_out)


def _conv_block(c_in: int, c_out: int, k: int, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv1d(c_in, c_out, k, padding=dilation * (k // 2), dilation=dilation),
                         nn.GELU())


class CVAE(nn.Module):
    """Conditional VAE: q(z | T_nf, T_f, L) and p(T_f | z, T_nf, L).

    The label L is a learned subject embedding (equivalent to a linear map of the one-hot label).
    With ``cfg.label_profile`` the decoder applies the label's fatigue profile to the input
    stance, per joint over the stance (``cfg.profile_knots`` knots, linearly interpolated to the
    frames), so the input keeps its own shape and the subject's fatigue is applied to it:
    ``cfg.profile_kind = "ratio"``: ``F_L * T_nf`` in physical units (N m), ``F_L`` a ratio of
    fatigued to non-fatigued torque (the paper's F^S); ``"offset"``: ``T_nf + D_L``, ``D_L`` a
    torque added (held in normalised units, i.e. N m / std of the channel). A correction
    computed from T_nf, z and L broadcast over the frames, and the stance phase, is added (two
    stride-2 convolutions, 300 -> 75 positions, dilated convolutions there, linear upsampling
    back to the frames and a last convolution). Without the profile: ``T_nf`` plus that correction. Inputs and outputs are
    normalised (per channel); the normalisation is kept in the network's buffers
    (:meth:`set_normalization`) so the ratio applies to physical torques. The encoder uses the
    same reduction and pools over the positions.
    """

    def __init__(self, n_channels: int, n_frames: int, n_labels: int, cfg: CVAEConfig) -> None:
        super().__init__()
        h, k = cfg.hidden, cfg.kernel_size
        self.n_channels, self.n_frames, self.n_labels, self.latent_dim = n_channels, n_frames, n_labels, cfg.latent_dim
        self.label = nn.Embedding(n_labels, cfg.label_dim)
        self.register_buffer("phase", phase_channels(n_frames), persistent=False)
        n_phase = self.phase.shape[1]

        def reducer(c_in: int) -> list[nn.Module]:
            return [nn.Conv1d(c_in, h, k, stride=2, padding=k // 2), nn.GELU(),
                    nn.Conv1d(h, h, k, stride=2, padding=k // 2), nn.GELU(),
                    _conv_block(h, h, k, 2), _conv_block(h, h, k, 4)]

        self.enc = nn.Sequential(*reducer(2 * n_channels + cfg.label_dim + n_phase))
        self.enc_out = nn.Linear(2 * h, 2 * cfg.latent_dim)
        self.dec = nn.Sequential(
            *reducer(n_channels + cfg.latent_dim + cfg.label_dim + n_phase),
            nn.Upsample(size=n_frames, mode="linear", align_corners=False),
            _conv_block(h, h, k),
        )
        self.dec_out = nn.Conv1d(h, n_channels, 1)
        self.label_profile = bool(cfg.label_profile)
        self.profile_kind = cfg.profile_kind
        # per-channel normalisation of the torques (physical = normalised * std + mean)
        self.register_buffer("t_mean", torch.zeros(n_channels))
        self.register_buffer("t_std", torch.ones(n_channels))
        if self.label_profile:
            start = 1.0 if self.profile_kind == "ratio" else 0.0  # no fatigue
            self.profile = nn.Parameter(torch.full((n_labels, cfg.profile_knots, n_channels), start))

    @torch.no_grad()
    def set_normalization(self, mean, std) -> None:
        """Per-channel mean and std of the normalised torques (physical units)."""
        self.t_mean.copy_(torch.as_tensor(mean, dtype=self.t_mean.dtype))
        self.t_std.copy_(torch.as_tensor(std, dtype=self.t_std.dtype))

    def fatigue_profile(self, label: torch.Tensor) -> torch.Tensor:
        """F_L (ratio) or D_L (offset, normalised units) of each label, [B, F, C], knots
        interpolated linearly to the frames.

        Ratio knots are used clamped to [0, PROFILE_MAX] (ratios of torque magnitudes; training
        may move a parameter outside, the clamp then holds it at the bound).
        """
        p = self.profile[label]
        if self.profile_kind == "ratio":
            p = p.clamp(0.0, self.PROFILE_MAX)
        return nn.functional.interpolate(p.transpose(1, 2), size=self.n_frames, mode="linear",
                                         align_corners=True).transpose(1, 2)

    #: Shrinkage of the least-squares profile towards 1 (no fatigue), relative to the mean
    #: squared control torque of the channel: frames where a joint's torque is near zero, and
    #: labels with few pairs, are not given extreme ratios.
    PROFILE_SHRINKAGE = 0.1
    #: Ratios of torque magnitudes: the profile is kept in [0, PROFILE_MAX].
    PROFILE_MAX = 3.0

    @torch.no_grad()
    def init_label_profile(self, t_nf: torch.Tensor, t_f: torch.Tensor, label: torch.Tensor) -> None:
        """Start each label's profile at the shrunk least-squares fit of its training pairs.

        Ratio, per label, frame and joint in physical units: ``(sum T_f T_nf + s) / (sum T_nf^2
        + s)`` with ``s = PROFILE_SHRINKAGE x`` the label's frame-mean of ``sum T_nf^2`` (towards
        1), clipped to [0, PROFILE_MAX]. Offset: ``sum (T_f - T_nf) / (n + PROFILE_SHRINKAGE n)``
        (the mean difference, shrunk towards 0). Then the knot values whose linear interpolation
        fits it best (least squares). Labels with fewer than 2 pairs keep "no fatigue". The
        convolutional correction starts at 0. Closed form, deterministic. Call
        :meth:`set_normalization` first; ``t_nf``, ``t_f`` are normalised [N, F, C].
        """
        if not self.label_profile:
            raise ValidationError("this CVAE has no label fatigue profile", column="label_profile",
                                  expected=True, actual=False)
        k = self.profile.shape[1]
        if k > self.n_frames:
            raise ValidationError("more profile knots than frames", column="profile_knots",
                                  expected=f"<= {self.n_frames}", actual=k)
        # frames = W @ knots, the linear interpolation of fatigue_profile (align_corners)
        w = nn.functional.interpolate(torch.eye(k, dtype=torch.float64)[None], size=self.n_frames,
                                      mode="linear", align_corners=True)[0].T
        mean, std = self.t_mean.to(torch.float64), self.t_std.to(torch.float64)
        for lab in range(self.n_labels):
            m = label == lab
            if int(m.sum()) < 2:
                continue
            if self.profile_kind == "offset":
                n = float(m.sum())
                diff = (t_f[m].to(torch.float64) - t_nf[m].to(torch.float64)).sum(dim=0)
                frames = diff / (n * (1.0 + self.PROFILE_SHRINKAGE))
            else:
                x = t_nf[m].to(torch.float64) * std + mean
                y = t_f[m].to(torch.float64) * std + mean
                den = (x * x).sum(dim=0)
                s = (self.PROFILE_SHRINKAGE * den.mean(dim=0, keepdim=True)).clamp(min=1e-12)
                frames = (((x * y).sum(dim=0) + s) / (den + s)).clamp(0.0, self.PROFILE_MAX)
            knots = torch.linalg.solve(w.T @ w, w.T @ frames)  # least squares through the knots
            if self.profile_kind == "ratio":
                knots = knots.clamp(0.0, self.PROFILE_MAX)
            self.profile[lab] = knots.to(self.profile)
        self.dec_out.weight.zero_()
        self.dec_out.bias.zero_()

    def _cond(self, label: torch.Tensor, b: int) -> list[torch.Tensor]:
        emb = self.label(label)[:, None, :].expand(b, self.n_frames, -1)
        return [emb, self.phase[None].expand(b, -1, -1)]

    def encode(self, t_nf: torch.Tensor, t_f: torch.Tensor, label: torch.Tensor):
        """[B, F, C] x2, [B] -> (mu [B, Z], logvar [B, Z])."""
        b = t_nf.shape[0]
        x = torch.cat([t_nf, t_f, *self._cond(label, b)], dim=2).transpose(1, 2)
        h = self.enc(x)
        mu, logvar = self.enc_out(torch.cat([h.mean(dim=2), h.amax(dim=2)], dim=1)).chunk(2, dim=1)
        return mu, logvar.clamp(-12.0, 8.0)

    def decode(self, z: torch.Tensor, t_nf: torch.Tensor, label: torch.Tensor, *,
               correction: bool = True) -> torch.Tensor:
        """[B, Z], [B, F, C], [B] -> T_f [B, F, C].

        ``correction=False`` leaves out the convolutional correction from (T_nf, z, L): the
        label's fatigue profile applied to the input alone (needs ``label_profile``).
        """
        base = t_nf
        if self.label_profile and self.profile_kind == "offset":
            base = t_nf + self.fatigue_profile(label)
        elif self.label_profile:
            physical = t_nf * self.t_std + self.t_mean
            base = (self.fatigue_profile(label) * physical - self.t_mean) / self.t_std
        if not correction:
            if not self.label_profile:
                raise ValidationError("a CVAE without a label fatigue profile has nothing but its correction",
                                      column="label_profile", expected=True, actual=False)
            return base
        b = t_nf.shape[0]
        zz = z[:, None, :].expand(b, self.n_frames, -1)
        x = torch.cat([t_nf, zz, *self._cond(label, b)], dim=2).transpose(1, 2)
        return base + self.dec_out(self.dec(x)).transpose(1, 2)

    def forward(self, t_nf, t_f, label):
        mu, logvar = self.encode(t_nf, t_f, label)
        z = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu)
        return self.decode(z, t_nf, label), mu, logvar

    @torch.no_grad()
    def generate(self, t_nf: torch.Tensor, label: torch.Tensor, z: torch.Tensor | None = None,
                 generator: torch.Generator | None = None, mean: bool = False,
                 correction: bool = True) -> torch.Tensor:
        """Decoder-only inference: z ~ N(0, I) (or z = 0 with ``mean=True``); ``correction``: as
        in :meth:`decode`."""
        b = t_nf.shape[0]
        if z is None:
            z = torch.zeros(b, self.latent_dim, device=t_nf.device)
            if not mean:
                z = torch.randn(b, self.latent_dim, generator=generator,
                                device="cpu").to(t_nf.device)
        return self.decode(z, t_nf, label, correction=correction)


def kl_per_dim(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, sigma^2) || N(0, I)) per sample and latent dimension, [B, Z]."""
    return 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar)


class FusionAE(nn.Module):
    """Plain autoencoder on torque sequences with a vector latent (for latent arithmetic).

    With ``cfg.linear_path`` the latent is the sum of a convolutional and a linear encoding, and
    the output the sum of a convolutional and a linear decoding; both paths are linear in the
    latent's use by fusion. :meth:`init_linear_path` sets the linear path to the principal
    components of the training data and zeroes the convolutional path's last layers, so training
    starts from the PCA reconstruction (on small data it adds little to it).
    """

    def __init__(self, n_channels: int, n_frames: int, cfg: FusionAEConfig) -> None:
        super().__init__()
        h, k = cfg.hidden, cfg.kernel_size
        self.n_channels, self.n_frames, self.latent_dim = n_channels, n_frames, cfg.latent_dim
        # Two stride-2 stages: frames -> ceil(frames / 4) positions.
        self.reduced = (n_frames + 3) // 4
        self.enc = nn.Sequential(
            nn.Conv1d(n_channels, h, k, stride=2, padding=k // 2), nn.GELU(),
            nn.Conv1d(h, h, k, stride=2, padding=k // 2), nn.GELU(),
        )
        self.to_latent = nn.Linear(h * self.reduced, cfg.latent_dim)
        self.from_latent = nn.Linear(cfg.latent_dim, h * self.reduced)
        self.dec = nn.Sequential(
            nn.GELU(), nn.Upsample(scale_factor=2, mode="linear", align_corners=False),
            nn.Conv1d(h, h, k, padding=k // 2), nn.GELU(),
            nn.Upsample(scale_factor=2, mode="linear", align_corners=False),
            nn.Conv1d(h, n_channels, k, padding=k // 2),
        )
        self.hidden = h
        self.linear_path = bool(cfg.linear_path)
        if self.linear_path:
            self.lin_enc = nn.Linear(n_frames * n_channels, cfg.latent_dim)
            self.lin_dec = nn.Linear(cfg.latent_dim, n_frames * n_channels)

    @torch.no_grad()
    def init_linear_path(self, x: torch.Tensor) -> None:
        """Linear path := PCA of ``x`` [N, F, C] (centred on its mean sequence); conv path := 0.

        Components beyond ``min(N, F * C)`` are zero. Deterministic (SVD of the data).
        """
        if not self.linear_path:
            raise ValidationError("this FusionAE has no linear path", column="linear_path",
                                  expected=True, actual=False)
        flat = x.reshape(x.shape[0], -1).to(torch.float64)
        mean = flat.mean(dim=0)
        _, _, vt = torch.linalg.svd(flat - mean, full_matrices=False)
        k = min(self.latent_dim, vt.shape[0])
        comps = torch.zeros(self.latent_dim, flat.shape[1], dtype=torch.float64)
        comps[:k] = vt[:k]
        self.lin_enc.weight.copy_(comps.to(self.lin_enc.weight))
        self.lin_enc.bias.copy_((-(comps @ mean)).to(self.lin_enc.bias))
        self.lin_dec.weight.copy_(comps.T.to(self.lin_dec.weight))
        self.lin_dec.bias.copy_(mean.to(self.lin_dec.bias))
        for layer in (self.to_latent, self.dec[-1]):
            layer.weight.zero_()
            layer.bias.zero_()

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """[B, F, C] -> [B, Z]."""
        h = self.enc(x.transpose(1, 2))
        z = self.to_latent(h.flatten(1))
        return z + self.lin_enc(x.flatten(1)) if self.linear_path else z

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """[B, Z] -> [B, F, C]."""
        h = self.from_latent(z).reshape(z.shape[0], self.hidden, self.reduced)
        out = self.dec(h)[:, :, : self.n_frames].transpose(1, 2)
        if self.linear_path:
            out = out + self.lin_dec(z).reshape(z.shape[0], self.n_frames, self.n_channels)
        return out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.decode(self.encode(x))
