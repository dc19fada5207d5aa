"""The image-conditioning option: depth images of point clouds, the image encoder, a zero-initialised
projection that leaves a trained network as it was, and a generator that trains and samples with images
(and refuses them without the option)."""

from __future__ import annotations

import math

import pytest
import torch

from tests.generation.test_generator import CLASSES, randomise
from topomesh.generation.generator import LatentGenerator, build_generator
from topomesh.generation.image_cond import ImageEncoder, depth_image, depth_images, view_rotation
from topomesh.generation.layers import Conditioning
from topomesh.generation.sparse_dit import SparseLatentDiT
from topomesh.generation.structure import StructureFlow


def test_view_rotation_is_a_rotation():
    r = view_rotation()
    torch.testing.assert_close(r @ r.T, torch.eye(3, dtype=r.dtype))
    assert math.isclose(float(torch.linalg.det(r)), 1.0, abs_tol=1e-12)


def test_depth_image_puts_a_point_where_the_view_projects_it_and_keeps_the_nearest():
    size = 16
    # with no turn, x runs along the columns, y up the rows and z towards the viewer
    a = torch.tensor([[0.5, 0.5, 0.9]])
    img = depth_image(a, size, degrees=(0.0, 0.0))
    r3 = math.sqrt(3.0)
    col, row = int((0.5 + r3) / (2 * r3) * size), int((r3 - 0.5) / (2 * r3) * size)
    assert img.shape == (1, size, size) and int((img > 0).sum()) == 1
    assert math.isclose(float(img[0, row, col]), (0.9 + r3) / (2 * r3), rel_tol=1e-6)
    # a second point behind the first on the same pixel changes nothing; one in front replaces it
    behind = depth_image(torch.tensor([[0.5, 0.5, 0.9], [0.5, 0.5, -0.9]]), size, degrees=(0.0, 0.0))
    assert torch.equal(behind, img)
    front = depth_image(torch.tensor([[0.5, 0.5, 0.9], [0.5, 0.5, 0.95]]), size, degrees=(0.0, 0.0))
    assert float(front[0, row, col]) > float(img[0, row, col])
    # empty, non-finite and malformed input
    assert torch.equal(depth_image(torch.zeros(0, 3), size), torch.zeros(1, size, size))
    assert torch.equal(depth_image(torch.tensor([[math.nan, 0.0, 0.0]]), size), torch.zeros(1, size, size))
    with pytest.raises(ValueError, match=r"\(P, 3\)"):
        depth_image(torch.zeros(4, 2))
    with pytest.raises(ValueError, match="size"):
        depth_image(a, 1)


def test_depth_images_of_a_box_show_its_proportions():
    g = torch.Generator().manual_seed(0)
    wide = torch.rand(4000, 3, generator=g) * torch.tensor([1.8, 0.4, 0.4]) - torch.tensor([0.9, 0.2, 0.2])
    tall = wide[:, [1, 0, 2]]
    imgs = depth_images([wide, tall], 32)
    assert imgs.shape == (2, 1, 32, 32)
    cols = [int((im[0] > 0).any(0).sum()) for im in imgs]
    rows = [int((im[0] > 0).any(1).sum()) for im in imgs]
    assert cols[0] > rows[0] and rows[1] > cols[1]  # wide spans more columns than rows, tall the reverse


def test_image_encoder_shapes_and_errors():
    enc = ImageEncoder(size=16, dim=24, channels=4)
    assert enc(torch.rand(3, 1, 16, 16)).shape == (3, 24)
    assert enc.spec() == {"size": 16, "dim": 24, "channels": 4}
    with pytest.raises(ValueError, match="multiple of 8"):
        ImageEncoder(size=12)
    with pytest.raises(ValueError, match=r"\(B, 1, 16, 16\)"):
        enc(torch.rand(3, 1, 8, 8))


def test_the_image_projection_starts_at_zero_so_the_network_is_unchanged():
    torch.manual_seed(0)
    plain, with_img = Conditioning(16, 2), Conditioning(16, 2, image_dim=8)
    with_img.load_state_dict(plain.state_dict(), strict=False)
    t, lab = torch.rand(3), torch.tensor([0, 1, 2])
    feats = torch.randn(3, 8)
    torch.testing.assert_close(with_img(t, lab, feats), plain(t, lab))
    with pytest.raises(ValueError, match="without image conditioning"):
        plain(t, lab, feats)
    with pytest.raises(ValueError, match=r"\(3, 8\) image features"):
        with_img(t, lab, torch.randn(3, 5))


def tiny_image_generator(size: int = 16, dim: int = 12) -> LatentGenerator:
    torch.manual_seed(0)
    return LatentGenerator(StructureFlow(2, 32, 2, 2, 2, 2.0, 4, image_dim=dim),
                           SparseLatentDiT(2, 4, 32, 2, 2, 64, 2.0, 4, image_dim=dim), CLASSES,
                           [0.5] * 4, [2.0] * 4, 8, 32, image_encoder=ImageEncoder(size, dim, 4))


def _batch(b: int = 2):
    coords = torch.tensor([[k, x, y, z] for k in range(b) for x in range(2, 5) for y in range(2, 5)
                           for z in (2, 5)])
    return coords, torch.randn(coords.shape[0], 4), torch.tensor([0, 1] * (b // 2))


def test_image_generator_trains_through_the_images_and_round_trips_its_spec():
    gen = tiny_image_generator()
    randomise(gen.structure)
    randomise(gen.dit)
    randomise(gen.image_encoder)  # every weight non-zero, the image projections included
    coords, feats, labels = _batch()
    images = torch.rand(2, 1, 16, 16)
    terms = gen.losses(coords, feats, labels, 8, images=images, image_dropout=0.0)
    (terms["structure"] + terms["latent"]).backward()
    enc_grad = [p.grad for p in gen.image_encoder.parameters()]
    assert all(g is not None and bool(torch.isfinite(g).all()) for g in enc_grad)
    assert any(float(g.abs().sum()) > 0 for g in enc_grad)
    # the images move the losses: other images, other velocities
    with torch.no_grad():
        g = torch.Generator().manual_seed(1)
        a = gen.losses(coords, feats, labels, 8, images=images, generator=g, image_dropout=0.0)
        g = torch.Generator().manual_seed(1)
        b = gen.losses(coords, feats, labels, 8, images=torch.rand(2, 1, 16, 16), generator=g, image_dropout=0.0)
    assert float(a["structure"]) != float(b["structure"]) and float(a["latent"]) != float(b["latent"])
    again = build_generator(gen.spec())
    again.load_state_dict(gen.state_dict())
    assert again.image_size == 16 and again.spec() == gen.spec()


def test_image_generator_samples_with_and_without_images():
    gen = tiny_image_generator()
    randomise(gen)
    images = torch.rand(3, 1, 16, 16)
    with_img = gen.sample(3, "shell", steps=2, cfg=2.0, images=images, seed=4)
    assert len(with_img) == 3 and all(s.feats.shape[1] == 4 for s in with_img)
    plain = gen.sample(3, "shell", steps=2, cfg=2.0, seed=4)  # the "no image" condition
    assert any(a.num_voxels != b.num_voxels or not torch.equal(a.feats, b.feats)
               for a, b in zip(with_img, plain, strict=True))
    # seeded: the same images and seed give the same samples
    again = gen.sample(3, "shell", steps=2, cfg=2.0, images=images, seed=4)
    assert all(torch.equal(a.coords, b.coords) and torch.equal(a.feats, b.feats)
               for a, b in zip(with_img, again, strict=True))
    with pytest.raises(ValueError, match="one image per sample"):
        gen.sample(2, "shell", steps=1, images=images)


def test_a_generator_without_the_option_refuses_images():
    from tests.generation.test_generator import tiny

    gen = tiny()
    with pytest.raises(ValueError, match="without image conditioning"):
        gen.sample(1, "shell", steps=1, images=torch.rand(1, 1, 16, 16))
    with pytest.raises(ValueError, match="image features of width"):
        LatentGenerator(StructureFlow(2, 32, 2, 2, 2, 2.0, 4), SparseLatentDiT(2, 4, 32, 2, 2, 64, 2.0, 4),
                        CLASSES, [0.5] * 4, [2.0] * 4, 8, 32, image_encoder=ImageEncoder(16, 12, 4))


def test_no_image_is_the_zero_image_it_trained_with():
    cond = Conditioning(16, 2, image_dim=8)
    with torch.no_grad():
        cond.image_proj.bias.normal_()  # a trained projection's bias is not zero
    t, lab = torch.rand(3), torch.tensor([0, 1, 2])
    torch.testing.assert_close(cond(t, lab), cond(t, lab, torch.zeros(3, 8)))
