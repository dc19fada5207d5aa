"""Ray casting against a triangle mesh with warp's BVH (``wp.Mesh`` + ``wp.mesh_query_ray``), CPU or CUDA.

The device is the one of the input tensors. Hits come back with their triangle id and barycentrics so that a
differentiable caller can recompute the hit points in torch: ``p = u * v0 + v * v1 + (1 - u - v) * v2``
for the hit triangle (v0, v1, v2) = verts[faces[face_ids]] (warp's convention, checked by the tests).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import warp as wp

from topomesh.utils.warp_setup import init_warp, warp_cpu_available


@wp.kernel
def cast_rays_kernel(mesh: wp.uint64, origins: wp.array(dtype=wp.vec3), dirs: wp.array(dtype=wp.vec3),
                     max_t: float, t_out: wp.array(dtype=float), face_out: wp.array(dtype=wp.int32),
                     uv_out: wp.array(dtype=wp.vec2), n_out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    q = wp.mesh_query_ray(mesh, origins[i], dirs[i], max_t)
    if q.result:
        t_out[i] = q.t
        face_out[i] = q.face
        uv_out[i] = wp.vec2(q.u, q.v)
        n_out[i] = q.normal
    else:
        t_out[i] = -1.0
        face_out[i] = -1
        uv_out[i] = wp.vec2(0.0, 0.0)
        n_out[i] = wp.vec3(0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RayHits:
    """Closest hit per ray; misses have hit False, t inf, face_id -1, zero barycentrics and normal."""

    hit: torch.Tensor  # (R,) bool
    t: torch.Tensor  # (R,) float32 distance along the unit ray direction
    face_ids: torch.Tensor  # (R,) int64
    bary: torch.Tensor  # (R, 2) float32 warp's (u, v)
    normals: torch.Tensor  # (R, 3) float32 unit face normal, oriented by the face winding


def cast_rays(verts: torch.Tensor, faces: torch.Tensor, origins: torch.Tensor, dirs: torch.Tensor,
              max_t: float = 1e6) -> RayHits:
    """Closest intersection of each ray (origins (R, 3), unit dirs (R, 3)) with the mesh verts (V, 3), faces (F, 3).

    An empty mesh gives all misses; faces with a non-finite vertex are ignored (face ids still index the
    input faces). Runs on the tensors' device (warp CPU or CUDA).
    """
    for name, t in (("verts", verts), ("origins", origins), ("dirs", dirs)):
        if t.dim() != 2 or t.shape[1] != 3:
            raise ValueError(f"{name} must be (N, 3), got {tuple(t.shape)}")
    if faces.dim() != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must be (F, 3), got {tuple(faces.shape)}")
    if origins.shape != dirs.shape:
        raise ValueError(f"origins {tuple(origins.shape)} and dirs {tuple(dirs.shape)} differ")
    if len({verts.device, faces.device, origins.device, dirs.device}) != 1:
        raise ValueError("verts, faces, origins and dirs must be on one device")
    if faces.numel() and (int(faces.min()) < 0 or int(faces.max()) >= verts.shape[0]):
        raise ValueError(f"face index out of range [0, {verts.shape[0]})")
    dev = origins.device
    n = origins.shape[0]
    keep = None
    if faces.numel() and not bool(torch.isfinite(verts).all()):
        ok = torch.isfinite(verts).all(dim=1)[faces].all(dim=1)
        keep = torch.nonzero(ok).squeeze(1)
        faces = faces[ok]
    if faces.shape[0] == 0 or n == 0:
        return RayHits(torch.zeros(n, dtype=torch.bool, device=dev), torch.full((n,), float("inf"), device=dev),
                       torch.full((n,), -1, dtype=torch.long, device=dev), torch.zeros(n, 2, device=dev),
                       torch.zeros(n, 3, device=dev))
    init_warp()  # idempotent; warp needs it before from_torch
    if dev.type == "cpu" and not warp_cpu_available():
        # a CUDA-only warp install cannot compile CPU kernels: cast on the GPU, answer on the CPU
        if not torch.cuda.is_available():
            raise RuntimeError("warp cannot run CPU kernels here (its CPU compiler is not installed) and no CUDA "
                               "device is available: reinstall warp-lang to render on the CPU")
        g = torch.device("cuda")
        hits = cast_rays(verts.to(g), faces.to(g), origins.to(g), dirs.to(g), max_t)
        return RayHits(*(t.cpu() for t in (hits.hit, hits.t, hits.face_ids, hits.bary, hits.normals)))
    wdev = str(dev)
    clean = torch.nan_to_num(verts.detach().to(torch.float32), nan=0.0, posinf=0.0, neginf=0.0)  # unused now
    pts = wp.from_torch(clean.contiguous(), dtype=wp.vec3)
    idx = wp.from_torch(faces.detach().to(torch.int32).contiguous().reshape(-1))
    mesh = wp.Mesh(points=pts, indices=idx)
    o = origins.detach().to(torch.float32).contiguous()
    d = dirs.detach().to(torch.float32).contiguous()
    t = torch.empty(n, dtype=torch.float32, device=dev)
    f = torch.empty(n, dtype=torch.int32, device=dev)
    uv = torch.empty(n, 2, dtype=torch.float32, device=dev)
    nrm = torch.empty(n, 3, dtype=torch.float32, device=dev)
    wp.launch(cast_rays_kernel, dim=n, device=wdev,
              inputs=[mesh.id, wp.from_torch(o, dtype=wp.vec3), wp.from_torch(d, dtype=wp.vec3), float(max_t),
                      wp.from_torch(t), wp.from_torch(f), wp.from_torch(uv, dtype=wp.vec2),
                      wp.from_torch(nrm, dtype=wp.vec3)])
    hit = f >= 0
    t = torch.where(hit, t, torch.full_like(t, float("inf")))
    fid = f.long()
    if keep is not None:
        fid = torch.where(hit, keep[fid.clamp(min=0)], fid)
    return RayHits(hit, t, fid, uv, nrm)
