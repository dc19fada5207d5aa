"""The generator weights file: round trips (fp32 exact, fp16 close), refusal of corrupt, foreign and
unsafe files, the VAE check; each shipped generator (32³ and 64³) loads and samples watertight shapes on the CPU."""

from __future__ import annotations

import copy
import io

import pytest
import torch

from tests.generation.nets import VAE_ID, small_generator
from tests.helpers import assert_valid_mesh
from tests.pretrained.unsafe import RAN, Payload
from topomesh.generation.decode import decode_latents
from topomesh.generation.latent_cache import latent_space_mismatch, vae_digest, vae_identity
from topomesh.generation.weights import (
    SHIPPED_CARDS,
    SHIPPED_GENERATORS,
    SHIPPED_IMAGE_GENERATOR,
    check_vae,
    load_generator,
    read_generator,
    record_decoder,
    save_generator,
    stage1_sampling,
    update_provenance,
)
from topomesh.pretrained import DEFAULT_WEIGHTS, WeightsError, load_autoencoder


def test_round_trip_fp32_is_exact_and_fp16_is_close(tmp_path):
    gen = small_generator()
    save_generator(tmp_path / "g.pt", gen, VAE_ID, {"note": "x"})
    again, info = load_generator(tmp_path / "g.pt")
    assert info.classes == ["a", "b"] and info.vae_sha256 == VAE_ID["state_sha256"] and info.dtype == "float32"
    assert info.provenance == {"note": "x"} and info.res == 16 and info.latent_res == 4
    for k, v in gen.state_dict().items():
        assert torch.equal(v, again.state_dict()[k]), k
    save_generator(tmp_path / "h.pt", gen, VAE_ID, fp16=True)
    half, hinfo = load_generator(tmp_path / "h.pt")
    assert hinfo.dtype == "float16"
    for k, v in gen.state_dict().items():
        assert torch.allclose(v, half.state_dict()[k], atol=1e-3, rtol=1e-3), k
    assert (tmp_path / "h.pt").stat().st_size < (tmp_path / "g.pt").stat().st_size


def test_update_provenance_keeps_the_network_and_the_card_shows_the_seeds(tmp_path):
    from topomesh.generation.model_card import write_card

    gen = small_generator()
    save_generator(tmp_path / "g.pt", gen, VAE_ID, {"note": "x"})
    before = read_generator(tmp_path / "g.pt")
    seeds = {"cfg": 3.0, "structure_cfg": 3.0, "steps": 25, "seeds": [0, 1],
             "classes": {"a": {"1nna_mean": 0.7, "1nna_sd": 0.02, "1nna_min": 0.68, "1nna_max": 0.72,
                               "cov_mean": 0.5, "cov_sd": 0.01, "seeds": 2}}}
    update_provenance(tmp_path / "g.pt", {"evaluation_seeds": seeds})
    after = read_generator(tmp_path / "g.pt")
    assert after["provenance"] == {"note": "x", "evaluation_seeds": seeds}
    assert after["config"] == before["config"] and after["state_sha256"] == before["state_sha256"]
    card = write_card(tmp_path / "g.pt", tmp_path / "card.md").read_text()
    assert "## Over sampling seeds" in card and "| a | 0.7 | 0.02 | 0.68 | 0.72 | 0.5 | 0.01 |" in card
    with pytest.raises(WeightsError, match="cannot update"):
        update_provenance(tmp_path / "g.pt", {"bad": object()})


def test_the_file_names_stage_ones_default_solver(tmp_path):
    """provenance 'sampling' is what topomesh-generate uses unless told otherwise; the card says it; a bad
    entry is refused when written and when read."""
    from topomesh.generation.model_card import write_card

    save_generator(tmp_path / "g.pt", small_generator(), VAE_ID)
    _, info = load_generator(tmp_path / "g.pt")
    assert info.sampling is None and stage1_sampling(info) == ("euler", None)
    assert "Euler at `--steps` (25) in both stages" in write_card(tmp_path / "g.pt", tmp_path / "c.md").read_text()
    update_provenance(tmp_path / "g.pt", {"sampling": {"structure_sampler": "heun", "structure_steps": 13}})
    _, info = load_generator(tmp_path / "g.pt")
    assert stage1_sampling(info) == ("heun", 13)
    assert stage1_sampling(info, steps=20) == ("heun", 20)        # the caller's steps, the file's solver
    assert stage1_sampling(info, "euler") == ("euler", None)      # the file's steps only with its solver
    assert stage1_sampling(info, "heun") == ("heun", 13)
    assert "stage 1 Heun, 13 steps; stage 2 Euler" in write_card(tmp_path / "g.pt", tmp_path / "c.md").read_text()
    for bad in ({"structure_sampler": "rk4", "structure_steps": 13}, {"structure_sampler": "heun"},
                {"structure_sampler": "heun", "structure_steps": 0}, {"structure_sampler": "heun",
                                                                      "structure_steps": 1.5}):
        with pytest.raises(WeightsError, match="provenance 'sampling' must be"):
            update_provenance(tmp_path / "g.pt", {"sampling": bad})
    obj = torch.load(tmp_path / "g.pt", weights_only=True)
    obj["provenance"]["sampling"] = {"structure_sampler": "rk4", "structure_steps": 4}
    torch.save(obj, tmp_path / "bad.pt")
    with pytest.raises(WeightsError, match=r"bad\.pt: provenance 'sampling' must be"):
        load_generator(tmp_path / "bad.pt")


def test_bad_files_are_refused(tmp_path):
    gen = small_generator()
    save_generator(tmp_path / "g.pt", gen, VAE_ID)
    obj = torch.load(tmp_path / "g.pt", weights_only=True)
    obj["state_dict"]["latent_mean"] = obj["state_dict"]["latent_mean"] + 1
    torch.save(obj, tmp_path / "corrupt.pt")
    with pytest.raises(WeightsError, match="do not match their checksum"):
        read_generator(tmp_path / "corrupt.pt")
    with pytest.raises(WeightsError, match="a Topo-VAE weights file, not a generator"):
        load_generator(DEFAULT_WEIGHTS)
    with pytest.raises(WeightsError, match="weights file not found"):
        load_generator(tmp_path / "missing.pt")
    buf = io.BytesIO()
    torch.save({"format": "topomesh.generation.weights", "payload": Payload()}, buf)
    (tmp_path / "unsafe.pt").write_bytes(buf.getvalue())
    with pytest.raises(WeightsError, match="refused"):
        load_generator(tmp_path / "unsafe.pt")
    assert not RAN
    torch.save({"pytorch-lightning_version": "2.0", "state_dict": {}}, tmp_path / "run.ckpt")
    with pytest.raises(WeightsError, match="export it first"):
        load_generator(tmp_path / "run.ckpt")
    obj = torch.load(tmp_path / "g.pt", weights_only=True)
    obj["state_dict"].pop("latent_std")
    from topomesh.pretrained.weights import state_digest

    obj["state_sha256"] = state_digest(obj["state_dict"])
    torch.save(obj, tmp_path / "short.pt")
    with pytest.raises(WeightsError, match="do not fit the generator"):
        load_generator(tmp_path / "short.pt")


def _nudged(vae, part: str):
    """A copy of ``vae`` with one parameter of ``part`` (encoder, latent, decoder) changed."""
    other = copy.deepcopy(vae)
    with torch.no_grad():
        next(getattr(other, part).parameters()).add_(1e-3)
    return other


def test_another_vae_is_refused_and_a_decoder_only_fine_tune_accepted(tmp_path):
    vae, _ = load_autoencoder()
    ident = vae_identity(vae, "runs/vae.pt")
    save_generator(tmp_path / "g.pt", small_generator(), {"state_sha256": ident["state_sha256"],
                                                           "latent_sha256": ident["latent_sha256"], "file": "vae.pt"})
    _, info = load_generator(tmp_path / "g.pt")
    check_vae(info, vae, "vae.pt")
    check_vae(info, _nudged(vae, "decoder"), "finetuned.pt")  # same latent space
    for part in ("encoder", "latent"):
        with pytest.raises(ValueError, match=rf"trained on the latents of VAE {vae_digest(vae)[:12]} \(vae\.pt\), "
                                             r"but other\.pt has latent sha256"):
            check_vae(info, _nudged(vae, part), "other.pt")


def test_a_generator_file_with_decoder_sha256_also_accepts_an_encoder_only_fine_tune(tmp_path):
    vae, _ = load_autoencoder()
    ident = vae_identity(vae, "runs/vae.pt")
    keys = ("state_sha256", "latent_sha256", "decoder_sha256")
    save_generator(tmp_path / "g.pt", small_generator(), {k: ident[k] for k in keys} | {"file": "vae.pt"})
    _, info = load_generator(tmp_path / "g.pt")
    for part in ("encoder", "latent", "decoder"):  # one side changed: the other still matches
        check_vae(info, _nudged(vae, part), "finetuned.pt")
    both = _nudged(_nudged(vae, "encoder"), "decoder")
    with pytest.raises(ValueError, match=r"but other\.pt has latent sha256 \w{12}, not \w{12}, and decoder sha256"):
        check_vae(info, both, "other.pt")


def test_record_decoder_adds_the_decoder_to_an_older_file(tmp_path):
    vae, _ = load_autoencoder()
    ident = vae_identity(vae, "runs/vae.pt")
    gen = small_generator()
    save_generator(tmp_path / "g.pt", gen, {"state_sha256": ident["state_sha256"],
                                            "latent_sha256": ident["latent_sha256"], "file": "vae.pt"})
    encoder_tuned = _nudged(vae, "encoder")
    with pytest.raises(ValueError, match="latent sha256"):
        check_vae(load_generator(tmp_path / "g.pt")[1], encoder_tuned, "finetuned.pt")
    with pytest.raises(ValueError, match="was not trained on the latents of this VAE"):
        record_decoder(tmp_path / "g.pt", encoder_tuned)
    record_decoder(tmp_path / "g.pt", vae)
    loaded, info = load_generator(tmp_path / "g.pt")
    assert info.decoder_sha256 == ident["decoder_sha256"]
    check_vae(info, encoder_tuned, "finetuned.pt")
    for k, t in gen.state_dict().items():  # the weights untouched
        assert torch.equal(loaded.state_dict()[k], t), k


def test_a_generator_file_without_latent_sha256_accepts_only_the_exact_vae(tmp_path):
    vae, _ = load_autoencoder()
    save_generator(tmp_path / "g.pt", small_generator(), {"state_sha256": vae_digest(vae), "file": "vae.pt"})
    _, info = load_generator(tmp_path / "g.pt")
    check_vae(info, vae, "vae.pt")
    with pytest.raises(ValueError, match=r"but finetuned\.pt has state sha256"):
        check_vae(info, _nudged(vae, "decoder"), "finetuned.pt")


@pytest.fixture(scope="module", params=sorted(SHIPPED_GENERATORS))
def shipped(request):
    path = SHIPPED_GENERATORS[request.param]
    if not path.is_file():
        pytest.fail(f"the shipped generator {path} is missing")
    gen, info = load_generator(path)
    vae, _ = load_autoencoder()
    bad = latent_space_mismatch(info.config["vae"], vae)
    if bad:
        pytest.fail(f"the shipped generator {path.name} was trained on the latents of VAE {info.vae_sha256[:12]}, "
                    f"the shipped VAE has {bad}: retrain it (docs/results.md says how), then "
                    f"python -m topomesh.cli.export_generator <run> {path})")
    return gen, info, vae


def test_the_shipped_generators_sample_watertight_shapes_on_the_cpu(shipped):
    gen, info, vae = shipped
    assert SHIPPED_GENERATORS[info.res] == info.path  # each file decodes at the resolution it is shipped for
    shipped_files = [*SHIPPED_GENERATORS.values(), SHIPPED_IMAGE_GENERATOR]
    assert sum(p.stat().st_size for p in shipped_files) <= 20_000_000
    assert SHIPPED_CARDS[info.res].is_file()
    # the 64^3 file samples stage 1 with Heun (its card's over-seeds table); the 32^3 one with Euler
    assert stage1_sampling(info) == {32: ("euler", None), 64: ("heun", 13)}[info.res]
    assert info.classes and next(gen.parameters()).device.type == "cpu"
    latents = gen.sample(2, info.classes[0], steps=10, cfg=3.0, seed=0)
    assert all(0 < z.num_voxels and int(z.coords.max()) < info.latent_res for z in latents)
    meshes = decode_latents(vae, latents)
    for m in meshes:
        assert not m.is_empty
        assert_valid_mesh(m.verts, m.faces, watertight=True)
        assert float(m.verts.abs().max()) <= 1.0 + 1e-6


def test_the_shipped_image_generator_samples_from_an_image_on_the_cpu():
    from topomesh.generation.image_cond import depth_image
    from topomesh.generation.weights import card_path

    if not SHIPPED_IMAGE_GENERATOR.is_file():
        pytest.fail(f"the shipped image-conditioned generator {SHIPPED_IMAGE_GENERATOR} is missing")
    gen, info = load_generator(SHIPPED_IMAGE_GENERATOR)
    vae, _ = load_autoencoder()
    check_vae(info, vae, "the shipped VAE")
    assert gen.image_size and card_path(SHIPPED_IMAGE_GENERATOR).is_file()
    # a flat box's image: every sample decodes to a watertight shape in the unit cube
    g = torch.Generator().manual_seed(0)
    box = torch.rand(4000, 3, generator=g) * torch.tensor([1.6, 0.5, 1.0]) - torch.tensor([0.8, 0.25, 0.5])
    image = depth_image(box, gen.image_size)
    latents = gen.sample(2, "box", steps=10, cfg=3.0, seed=0, images=image[None].expand(2, *image.shape))
    for m in decode_latents(vae, latents):
        assert not m.is_empty
        assert_valid_mesh(m.verts, m.faces, watertight=True)
        assert float(m.verts.abs().max()) <= 1.0 + 1e-6
