"""Rectified flow: the Euler sampler on an analytic velocity field, and loss + sampler learning a toy
2-D Gaussian mixture (the samples' moments match the data's)."""

from __future__ import annotations

import pytest
import torch

from topomesh.generation import flow


def gaussian_velocity(mu: torch.Tensor, sigma: torch.Tensor):
    """The exact rectified-flow velocity E[eps - x0 | x_t] for data x0 ~ N(mu, diag(sigma²))."""

    def v(x, t):
        t = t[:, None].to(x.dtype)
        a = 1 - t
        var = a * a * sigma ** 2 + t * t
        d = x - a * mu
        return t / var * d - (mu + a * sigma ** 2 / var * d)

    return v


def test_euler_sampler_transports_noise_to_the_data_gaussian():
    mu, sigma = torch.tensor([1.5, -0.5], dtype=torch.float64), torch.tensor([0.3, 0.8], dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    noise = torch.randn(40000, 2, generator=g, dtype=torch.float64)
    x = flow.euler_sample(gaussian_velocity(mu, sigma), noise, steps=200)
    assert torch.allclose(x.mean(0), mu, atol=0.02)
    assert torch.allclose(x.std(0), sigma, rtol=0.03)
    # one step is a straight jump x1 - v(x1, 1) = x1 - (x1 - mu) ... exactly the mean: the path's end is E[x0]
    one = flow.euler_sample(gaussian_velocity(mu, sigma), noise[:5], steps=1)
    assert torch.allclose(one, mu.expand(5, 2), atol=1e-9)


def test_heun_sampler_is_second_order_and_beats_euler_at_equal_cost():
    """For Gaussian data the flow maps noise eps to exactly mu + sigma eps: Heun's error falls about
    4x when the steps double (second order), Euler's about 2x, and Heun with n steps (2n velocity calls)
    is closer than Euler with 2n."""
    mu, sigma = torch.tensor([1.5, -0.5], dtype=torch.float64), torch.tensor([0.3, 0.8], dtype=torch.float64)
    noise = torch.randn(500, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    exact = mu + sigma * noise
    v = gaussian_velocity(mu, sigma)

    def err(sampler, n):
        return (flow.ode_sample(sampler, v, noise, n) - exact).abs().max().item()

    assert 3.0 < err("heun", 8) / err("heun", 16) < 5.0
    assert 1.5 < err("euler", 8) / err("euler", 16) < 2.5
    assert err("heun", 8) < 0.2 * err("euler", 16)
    with pytest.raises(ValueError, match="unknown sampler 'rk4'"):
        flow.ode_sample("rk4", v, noise, 4)


def test_time_grid_runs_from_noise_to_data():
    t = flow.time_grid(5)
    assert t[0] == 1 and t[-1] == 0 and bool((t[1:] < t[:-1]).all())
    s = flow.time_grid(8, shift=3.0)
    assert s[0] == 1 and s[-1] == 0 and bool((s[1:-1] > flow.time_grid(8)[1:-1]).all())  # more steps near noise
    with pytest.raises(ValueError, match="steps must be >= 1"):
        flow.time_grid(0)


def test_guidance_mixes_the_two_velocities():
    c, u = torch.tensor([2.0, 1.0]), torch.tensor([0.5, 1.0])
    assert torch.equal(flow.guided(c, u, 1.0), c) and torch.equal(flow.guided(c, u, 0.0), u)
    assert torch.allclose(flow.guided(c, u, 3.0), torch.tensor([5.0, 1.0]))


def test_training_times_lie_in_the_unit_interval():
    for mode in flow.T_SAMPLINGS:
        t = flow.sample_t(1000, "cpu", mode, generator=torch.Generator().manual_seed(1))
        assert t.shape == (1000,) and bool(((t > 0) & (t < 1)).all())
    with pytest.raises(ValueError, match="unknown time sampling"):
        flow.sample_t(4, "cpu", "beta")


def test_loss_is_zero_for_the_exact_velocity_of_a_point_mass():
    # data = one point: the velocity at x_t on its path is (x_t - x0) / t, exactly eps - x0
    x0 = torch.tensor([[0.7, -1.2]]).expand(64, 2)
    t = flow.sample_t(64, "cpu", "uniform", generator=torch.Generator().manual_seed(2))
    loss = flow.flow_matching_loss(lambda x, tt: (x - x0) / tt[:, None], x0, t)
    assert float(loss) < 1e-10
    assert float(flow.flow_matching_loss(lambda x, tt: torch.zeros_like(x), x0, t)) > 0.5


def test_flow_matching_learns_a_gaussian_mixture():
    torch.manual_seed(0)
    centres = torch.tensor([[-2.0, 0.0], [2.0, 1.0]])

    def data(n):
        return centres[torch.randint(0, 2, (n,))] + 0.5 * torch.randn(n, 2)

    net = torch.nn.Sequential(torch.nn.Linear(3, 128), torch.nn.SiLU(), torch.nn.Linear(128, 128), torch.nn.SiLU(),
                              torch.nn.Linear(128, 2))
    opt = torch.optim.Adam(net.parameters(), 3e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, 800)

    def velocity(x, t):
        return net(torch.cat((x, t[:, None]), dim=1))

    for _ in range(800):
        loss = flow.flow_matching_loss(velocity, data(256), flow.sample_t(256, "cpu", "uniform"))
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    s = flow.euler_sample(velocity, torch.randn(8000, 2), steps=50)
    ref = data(200000)
    assert torch.allclose(s.mean(0), ref.mean(0), atol=0.25)
    assert torch.allclose(torch.cov(s.T), torch.cov(ref.T), atol=0.35, rtol=0.1)
    # both modes are there, each with about half of the mass
    right = float((s[:, 0] > 0).float().mean())
    assert 0.4 < right < 0.6
