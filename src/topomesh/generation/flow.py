"""Rectified flow (flow matching with straight paths), as TRELLIS trains its two stages.

Convention: ``t = 0`` is data and ``t = 1`` is noise, on the straight path

    x_t = (1 - t) x_0 + t eps,        eps ~ N(0, I)

whose velocity ``dx_t / dt = eps - x_0`` is what the network predicts (``velocity_target``). The
loss is its mean squared error. Sampling integrates ``dx/dt = v(x, t)`` from pure noise at ``t = 1``
down to ``t = 0`` with Euler steps (``euler_sample``) or Heun's second-order steps (``heun_sample``:
two velocity calls a step, an error that falls with the square of the step). Classifier-free guidance
mixes the velocities of one conditional and one unconditional pass: ``v = v_uncond + scale (v_cond - v_uncond)``
(``scale = 1``: the conditional model alone; 0: the unconditional one).

Everything here is a pure tensor function; the device follows the inputs. Random numbers are drawn
from a CPU ``torch.Generator`` when one is given and moved to the device, so CPU and CUDA runs with
the same seed draw the same noise.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import torch

T_SAMPLINGS = ("uniform", "logit_normal")
SAMPLERS = ("euler", "heun")


def randn(shape, generator: torch.Generator | None, device, dtype=torch.float32) -> torch.Tensor:
    """Standard normal noise of ``shape`` from ``generator`` (CPU) moved to ``device``."""
    if generator is None:
        return torch.randn(shape, device=device, dtype=dtype)
    return torch.randn(shape, generator=generator, dtype=dtype).to(device)


def sample_t(n: int, device, mode: str = "logit_normal", mean: float = 0.0, std: float = 1.0,
             generator: torch.Generator | None = None) -> torch.Tensor:
    """(n,) training times in (0, 1): uniform, or logit-normal (sigmoid of N(mean, std²), which
    weighs the middle of the path more, as SD3 and TRELLIS train)."""
    if mode not in T_SAMPLINGS:
        raise ValueError(f"unknown time sampling {mode!r}; choose one of {T_SAMPLINGS}")
    if mode == "uniform":
        u = torch.rand((n,), generator=generator) if generator is not None else torch.rand((n,))
        return u.to(device)
    return torch.sigmoid(mean + std * randn((n,), generator, "cpu")).to(device)


def interpolate(x0: torch.Tensor, eps: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """x_t = (1 - t) x0 + t eps; ``t`` broadcasts against x0 (e.g. (B, 1, ...) or (N, 1))."""
    return (1.0 - t) * x0 + t * eps


def velocity_target(x0: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
    """The straight path's velocity eps - x0 (what the network regresses)."""
    return eps - x0


def flow_matching_loss(velocity: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], x0: torch.Tensor,
                       t: torch.Tensor, eps: torch.Tensor | None = None,
                       t_index: torch.Tensor | None = None) -> torch.Tensor:
    """Mean squared error of ``velocity(x_t, t)`` against ``eps - x0``.

    Args:
        velocity: the network, called as ``velocity(x_t, t)`` with ``t`` (B,) one time per item.
        x0: (B, ...) data, or (N, C) rows of a ragged batch (then ``t_index`` (N,) gives each row's item).
        t: (B,) times in [0, 1].  eps: noise like x0 (default: fresh standard normal).
    Returns:
        scalar loss (mean over every element).
    """
    eps = torch.randn_like(x0) if eps is None else eps
    tt = t[t_index] if t_index is not None else t
    tt = tt.reshape(tt.shape[0], *([1] * (x0.dim() - 1))).to(x0.dtype)
    pred = velocity(interpolate(x0, eps, tt), t)
    return (pred.float() - velocity_target(x0, eps).float()).square().mean()


def time_grid(steps: int, shift: float = 1.0, device=None) -> torch.Tensor:
    """(steps + 1,) times from 1 down to 0. ``shift`` > 1 spends more steps near the noise end
    (t' = s t / (1 + (s - 1) t), TRELLIS' ``rescale_t``); 1 gives uniform steps."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if shift <= 0:
        raise ValueError(f"shift must be > 0, got {shift}")
    t = torch.linspace(1.0, 0.0, steps + 1, device=device)
    return shift * t / (1.0 + (shift - 1.0) * t)


def guided(v_cond: torch.Tensor, v_uncond: torch.Tensor, scale: float) -> torch.Tensor:
    """Classifier-free guidance: v_uncond + scale (v_cond - v_uncond)."""
    return v_uncond + scale * (v_cond - v_uncond)


@torch.no_grad()
def euler_sample(velocity: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], noise: torch.Tensor,
                 steps: int = 25, shift: float = 1.0, batch_size: int | None = None) -> torch.Tensor:
    """Integrate dx/dt = velocity(x, t) from ``noise`` at t = 1 to t = 0 in ``steps`` Euler steps.

    Args:
        velocity: called as ``velocity(x, t)`` with ``t`` (batch_size,) the current time of every item.
        noise: the starting point x_1, (B, ...) (or ragged rows, then pass ``batch_size``).
        batch_size: the number of items of a ragged ``noise`` (default: ``noise.shape[0]``).
    Returns:
        x_0, like noise.
    """
    ts = time_grid(steps, shift, noise.device)
    b = noise.shape[0] if batch_size is None else batch_size
    x = noise
    for t0, t1 in itertools.pairwise(ts):
        v = velocity(x, t0.expand(b))
        x = x + (t1 - t0) * v.to(x.dtype)
    return x


@torch.no_grad()
def heun_sample(velocity: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], noise: torch.Tensor,
                steps: int = 13, shift: float = 1.0, batch_size: int | None = None) -> torch.Tensor:
    """Integrate dx/dt = velocity(x, t) from t = 1 to 0 with Heun's method (the trapezoidal
    predictor-corrector of EDM): each step takes an Euler step, evaluates the velocity there and
    moves by the mean of the two velocities. ``2 * steps`` velocity calls; arguments as ``euler_sample``."""
    ts = time_grid(steps, shift, noise.device)
    b = noise.shape[0] if batch_size is None else batch_size
    x = noise
    for t0, t1 in itertools.pairwise(ts):
        v0 = velocity(x, t0.expand(b)).to(x.dtype)
        v1 = velocity(x + (t1 - t0) * v0, t1.expand(b)).to(x.dtype)
        x = x + (t1 - t0) * 0.5 * (v0 + v1)
    return x


def check_sampler(sampler: str) -> None:
    """Raises ValueError unless ``sampler`` is one of ``SAMPLERS``."""
    if sampler not in SAMPLERS:
        raise ValueError(f"unknown sampler {sampler!r}; choose one of {SAMPLERS}")


def ode_sample(sampler: str, velocity: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
               noise: torch.Tensor, steps: int, shift: float = 1.0, batch_size: int | None = None) -> torch.Tensor:
    """``euler_sample`` or ``heun_sample`` by name (``SAMPLERS``)."""
    check_sampler(sampler)
    fn = euler_sample if sampler == "euler" else heun_sample
    return fn(velocity, noise, steps, shift, batch_size=batch_size)
