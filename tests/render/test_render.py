"""Ray-cast renders of analytic shapes: disc area, depth, barycentrics, shading and image helpers."""

import math

import pytest
import torch
import trimesh

from topomesh.render import cast_rays, frame_mesh, look_at, png_bytes, render_mesh, side_by_side

R = 0.5


def _sphere(device="cpu"):
    m = trimesh.creation.icosphere(4, radius=R)
    return (torch.tensor(m.vertices, dtype=torch.float32, device=device),
            torch.tensor(m.faces, dtype=torch.long, device=device))


def test_orthographic_sphere_is_a_disc_at_the_right_depth():
    v, f = _sphere()
    cam = look_at((0, 0, 3), (0, 0, 0), width=64, height=64, half_height=1.0)  # 2 x 2 world units
    r = render_mesh(v, f, cam)
    pixel_area = (2.0 / 64) ** 2
    assert int(r.hit.sum()) * pixel_area == pytest.approx(math.pi * R * R, rel=0.03)
    centre = r.depth[31:33, 31:33]
    assert torch.allclose(centre, torch.tensor(3.0 - R), atol=2e-3)  # faces sag < 2e-3 inside the sphere
    assert bool(torch.isinf(r.depth[~r.hit]).all()) and bool((r.face_ids[~r.hit] == -1).all())
    assert bool((r.image[~r.hit] == 255).all())  # white background
    # key light l ~ (-0.4, 0.6, 1) / |.| in world (camera on +z, y up): grey = 0.15 + 0.85 |n . l|
    light = torch.tensor([-0.4, 0.6, 1.0]) / math.sqrt(1.52)
    expect = 255 * (0.15 + 0.85 * float((r.normals[32, 32] @ light).abs()))
    assert int(r.image[32, 32, 0]) == pytest.approx(expect, abs=1)
    assert float(r.normals[32, 32, 2]) > 0.99
    g, hit = r.image[..., 0].float(), r.hit
    assert float(g[:32, :32][hit[:32, :32]].mean()) > float(g[32:, 32:][hit[32:, 32:]].mean()) + 50  # lit above-left


def test_perspective_sphere_subtends_the_expected_angle():
    v, f = _sphere()
    d, fov = 2.0, 60.0
    cam = look_at((0, 0, d), (0, 0, 0), width=64, height=64, fov=fov)
    r = render_mesh(v, f, cam)
    radius_px = math.tan(math.asin(R / d)) / math.tan(math.radians(fov / 2)) * 32
    assert int(r.hit.sum()) == pytest.approx(math.pi * radius_px**2, rel=0.04)
    assert float(r.depth[31:33, 31:33].mean()) == pytest.approx(d - R, abs=3e-3)


def test_barycentrics_and_face_ids_recompute_the_hit_points():
    v, f = _sphere()
    cam = frame_mesh(v, width=48, height=40)
    o, d = cam.rays()
    h = cast_rays(v, f, o, d)
    assert 0.2 < float(h.hit.float().mean()) < 0.9
    tri = v[f[h.face_ids[h.hit]]]
    u, w = h.bary[h.hit, :1], h.bary[h.hit, 1:]
    p = u * tri[:, 0] + w * tri[:, 1] + (1 - u - w) * tri[:, 2]
    assert torch.allclose(p, o[h.hit] + h.t[h.hit, None] * d[h.hit], atol=1e-5)
    # outward winding: the camera sees front faces, normals point against the rays
    assert float((h.normals[h.hit] * d[h.hit]).sum(1).max()) < 0


def test_faces_with_nan_vertices_are_ignored():
    v, f = _sphere()
    bad_v = torch.cat((torch.full((1, 3), math.nan), v))
    bad_f = torch.cat((torch.tensor([[0, 1, 2]]), f + 1))  # a NaN face first, then the sphere shifted by one
    cam = look_at((0, 0, 3), (0, 0, 0), width=32, height=32, half_height=1.0)
    a, b = render_mesh(v, f, cam), render_mesh(bad_v, bad_f, cam)
    assert torch.equal(a.hit, b.hit) and torch.equal(a.face_ids[a.hit] + 1, b.face_ids[b.hit])


def test_modes_framing_and_empty_mesh():
    v, f = _sphere()
    for mode in ("normals", "shaded", "depth"):
        img = render_mesh(v, f, mode=mode, width=32, height=24).image
        assert img.shape == (24, 32, 3) and img.dtype == torch.uint8
        assert int((img != 255).any(dim=2).sum()) > 100
    n = render_mesh(v, f, look_at((0, 0, 3), (0, 0, 0), width=32, height=32), mode="normals").image
    assert int(n[16, 16, 2]) > 250 and abs(int(n[16, 16, 0]) - 128) < 10  # centre normal faces the camera
    r = render_mesh(v[:0], f[:0], width=16, height=16)
    assert not bool(r.hit.any()) and bool((r.image == 255).all())
    with pytest.raises(ValueError, match="shading mode"):
        render_mesh(v, f, mode="phong", width=8, height=8)
    with pytest.raises(ValueError, match="out of range"):
        cast_rays(v, f + 10_000, torch.zeros(1, 3), torch.tensor([[0.0, 0.0, 1.0]]))


def test_side_by_side_and_png():
    a = torch.zeros(10, 20, 3, dtype=torch.uint8)
    b = torch.full((16, 8, 3), 7, dtype=torch.uint8)
    s = side_by_side([a, b], gap=2)
    assert s.shape == (16, 30, 3) and int(s[0, 25, 0]) == 7 and int(s[12, 5, 0]) == 255
    data = png_bytes(s)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError):
        side_by_side([])


def test_cpu_and_device_renders_agree(device):
    v, f = _sphere()
    a = render_mesh(v, f, width=32, height=32)
    b = render_mesh(v.to(device), f.to(device), width=32, height=32)
    assert torch.equal(a.hit, b.hit.cpu())
    assert torch.allclose(a.depth[a.hit], b.depth.cpu()[a.hit], atol=1e-4)


def test_cpu_tensors_without_warp_cpu_backend(monkeypatch):
    """A CUDA-only warp install: CPU tensors are cast on the GPU (answers on the CPU), or a clear error."""
    from topomesh.render import raycast

    v, f = _sphere()
    o = torch.tensor([[0.0, 0.0, 2.0]]).repeat(4, 1)
    d = torch.tensor([[0.0, 0.0, -1.0]]).repeat(4, 1)
    monkeypatch.setattr(raycast, "warp_cpu_available", lambda: False)
    if not torch.cuda.is_available():
        with pytest.raises(RuntimeError, match="cannot run CPU kernels"):
            cast_rays(v, f, o, d)
        return
    hits = cast_rays(v, f, o, d)
    assert hits.hit.all() and hits.t.device.type == "cpu"
    assert torch.allclose(hits.t, torch.full((4,), 2.0 - R), atol=2e-2)
