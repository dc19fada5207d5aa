"""The weights format: the shipped file loads with weights_only and rebuilds the network; save -> load
is exact (fp32) or the float16 rounding (fp16); corrupt, unsafe and mismatched files are refused with
a clear error, and no pickled code ever runs."""

from __future__ import annotations

import io

import pytest
import torch

from tests.pretrained.nets import TINY_NETWORK, outputs, tiny_config, tiny_model
from tests.pretrained.unsafe import RAN, Payload
from topomesh.models.autoencoder import MeshAutoencoder
from topomesh.pretrained import spec
from topomesh.pretrained.weights import (
    DEFAULT_WEIGHTS,
    FORMAT,
    WeightsError,
    load_autoencoder,
    read_weights,
    resolve_device,
    save_weights,
    update_data_settings,
    update_provenance,
)


def test_shipped_weights_are_plain_tensors_and_rebuild_the_network():
    raw = torch.load(DEFAULT_WEIGHTS, map_location="cpu", weights_only=True)  # no custom class inside
    assert raw["format"] == FORMAT
    model, info = load_autoencoder()
    assert isinstance(model, MeshAutoencoder) and not model.training
    assert info.path == DEFAULT_WEIGHTS and info.source == "weights"
    state = model.state_dict()
    assert set(state) == set(raw["state_dict"])
    for name, t in raw["state_dict"].items():  # every stored tensor is in the model, as stored (fp16 -> fp32 exact)
        assert torch.equal(state[name].to(t.dtype), t), name
    assert info.num_params == sum(p.numel() for p in model.parameters()) > 0
    assert {64, 128} <= set(info.resolutions) and info.default_res in info.resolutions
    assert DEFAULT_WEIGHTS.stat().st_size <= 10 * 2**20  # the budget for the shipped file
    assert all(model.encoder.check_res(r) == r for r in info.resolutions)  # offered resolutions run


def test_fp32_round_trip_gives_identical_outputs(tmp_path):
    model = tiny_model()
    path = tmp_path / "w.pt"
    n = save_weights(path, model, tiny_config(), {"note": "test"})
    assert n == path.stat().st_size
    loaded, info = load_autoencoder(path)
    assert info.dtype == "float32" and info.provenance == {"note": "test"}
    a, b = outputs(model), outputs(loaded)
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_fp16_round_trip_is_the_float16_rounding_and_smaller(tmp_path):
    model = tiny_model()
    save_weights(tmp_path / "w32.pt", model, tiny_config())
    save_weights(tmp_path / "w16.pt", model, tiny_config(), fp16=True)
    loaded, info = load_autoencoder(tmp_path / "w16.pt")
    assert info.dtype == "float16"
    for name, t in model.state_dict().items():
        want = t.half().float() if t.is_floating_point() else t
        assert torch.equal(loaded.state_dict()[name], want), name
    assert (tmp_path / "w16.pt").stat().st_size < 0.7 * (tmp_path / "w32.pt").stat().st_size


def test_update_provenance_keeps_the_tensors_bit_for_bit(tmp_path):
    path = tmp_path / "w.pt"
    save_weights(path, tiny_model(), tiny_config(), {"a": 1}, fp16=True)
    before = read_weights(path)
    update_provenance(path, {"heldout": {"64": {"means": {"f1": 0.5}}}})
    after = read_weights(path)
    assert after["provenance"] == {"a": 1, "heldout": {"64": {"means": {"f1": 0.5}}}}
    assert after["state_sha256"] == before["state_sha256"]
    assert all(torch.equal(after["state_dict"][k], v) for k, v in before["state_dict"].items())


def test_update_data_settings_keeps_the_tensors_and_checks_the_config(tmp_path):
    from topomesh.pretrained.reconstruct import default_samples

    path = tmp_path / "w.pt"
    save_weights(path, tiny_model(), tiny_config(), {"a": 1}, fp16=True)
    before = read_weights(path)
    _, info = load_autoencoder(path)
    assert default_samples(info, 32) == 2048  # no samples_res: the training count at every resolution
    update_data_settings(path, {"samples_res": 16})
    after = read_weights(path)
    assert after["config"]["data"]["samples_res"] == 16 and after["provenance"] == {"a": 1}
    assert after["state_sha256"] == before["state_sha256"]
    assert all(torch.equal(after["state_dict"][k], v) for k, v in before["state_dict"].items())
    _, info = load_autoencoder(path)
    assert default_samples(info, 16) == 2048 and default_samples(info, 32) == 4 * 2048
    with pytest.raises(WeightsError, match="samples_res must be null or a power of two"):
        update_data_settings(path, {"samples_res": 24})


def test_a_pickled_custom_class_is_refused_and_never_runs(tmp_path):
    path = tmp_path / "evil.pt"
    save_weights(path, tiny_model(), tiny_config())
    obj = torch.load(path, weights_only=True)
    obj["provenance"] = {"payload": Payload()}
    torch.save(obj, path)
    with pytest.raises(WeightsError, match=r"refused.*weights_only=True"):
        load_autoencoder(path)
    assert RAN == []


def test_torch_load_is_only_called_with_weights_only(tmp_path, monkeypatch):
    calls = []
    real = torch.load

    def spy(*args, **kwargs):
        calls.append(kwargs.get("weights_only"))
        return real(*args, **kwargs)

    monkeypatch.setattr(torch, "load", spy)
    save_weights(tmp_path / "w.pt", tiny_model(), tiny_config())
    load_autoencoder(tmp_path / "w.pt")
    load_autoencoder()
    read_weights(tmp_path / "w.pt")
    assert calls and all(c is True for c in calls), calls


def _corrupt(path, how: str) -> None:
    data = bytearray(path.read_bytes())
    if how == "truncated":
        data = data[: len(data) // 2]
    elif how == "garbage":
        data = bytearray(b"not a weights file at all" * 10)
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("how", ["truncated", "garbage"])
def test_damaged_files_give_a_one_line_error(tmp_path, how):
    path = tmp_path / "w.pt"
    save_weights(path, tiny_model(), tiny_config())
    _corrupt(path, how)
    with pytest.raises(WeightsError, match="not a readable weights file") as info:
        load_autoencoder(path)
    assert "\n" not in str(info.value)


def test_changed_tensor_bytes_fail_the_checksum(tmp_path):
    path = tmp_path / "w.pt"
    save_weights(path, tiny_model(), tiny_config())
    obj = torch.load(path, weights_only=True)
    name = next(k for k, v in obj["state_dict"].items() if v.is_floating_point())
    obj["state_dict"][name].view(-1)[0] += 1.0  # a flipped weight with the old checksum
    buf = io.BytesIO()
    torch.save(obj, buf)
    path.write_bytes(buf.getvalue())
    with pytest.raises(WeightsError, match="checksum"):
        load_autoencoder(path)


def test_missing_file_and_foreign_files(tmp_path):
    with pytest.raises(WeightsError, match="not found"):
        load_autoencoder(tmp_path / "none.pt")
    torch.save({"some": torch.zeros(2)}, tmp_path / "other.pt")
    with pytest.raises(WeightsError, match="neither a topomesh weights file nor a Lightning checkpoint"):
        load_autoencoder(tmp_path / "other.pt")
    torch.save({"pytorch-lightning_version": "2.0", "state_dict": {}}, tmp_path / "x.ckpt")
    with pytest.raises(WeightsError, match="carries no architecture"):
        load_autoencoder(tmp_path / "x.ckpt")


def test_weights_that_do_not_fit_the_config_are_refused(tmp_path):
    path = tmp_path / "w.pt"
    wider = {**TINY_NETWORK, "latent": {**TINY_NETWORK["latent"]}}
    wider["encoder"] = {**TINY_NETWORK["encoder"], "out_channels": 16}
    wider["latent"]["in_channels"] = 16
    save_weights(path, tiny_model(), tiny_config(network=wider))
    with pytest.raises(WeightsError, match="do not fit the network"):
        load_autoencoder(path)


@pytest.mark.parametrize("target", ["os.system", "torch.nn.Linear", "topomesh.remesh.pipeline.Remesher",
                                    "topomesh.models.nope.Missing", "topomesh"])
def test_only_topomesh_module_classes_are_built(target):
    bad = {**TINY_NETWORK, "latent": {**TINY_NETWORK["latent"], "_target_": target}}
    with pytest.raises(spec.SpecError, match="_target_"):
        spec.build_autoencoder(bad)


def test_config_checks_name_the_key():
    with pytest.raises(spec.SpecError, match="default_res"):
        spec.check_config(tiny_config(default_res=64))
    with pytest.raises(spec.SpecError, match="resolutions"):
        spec.check_config(tiny_config(resolutions=[24]))
    with pytest.raises(spec.SpecError, match="not a plain value"):
        spec.check_config(tiny_config(metrics={"seed": object()}))
    with pytest.raises(WeightsError, match="cannot save"):
        save_weights("unused.pt", tiny_model(), tiny_config(), {"version": torch.__version__})  # a str subclass


def test_resolution_and_device_checks(tmp_path):
    save_weights(tmp_path / "w.pt", tiny_model(), tiny_config())
    _, info = load_autoencoder(tmp_path / "w.pt")
    assert info.check_res(None) == 16 and info.check_res(32) == 32
    with pytest.raises(ValueError, match="power of two"):
        info.check_res(24)
    with pytest.raises(ValueError, match="not supported"):
        info.check_res(64)
    with pytest.raises(ValueError, match="cpu or cuda"):
        resolve_device("meta")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA is not available"):
            load_autoencoder(tmp_path / "w.pt", "cuda")


def test_the_shipped_model_card_is_the_one_its_weights_generate():
    from topomesh.pretrained.model_card import model_card

    _, info = load_autoencoder()
    card = model_card(info, DEFAULT_WEIGHTS.stat().st_size)
    assert card.startswith(f"# Model card: {DEFAULT_WEIGHTS.name}\n")
    # the train / held-out gap reads as training items, not as a resolution
    head = card.split("## Provenance")[0]
    assert "training items" in head and "_training_items" not in head
    # each held-out block says what was scored: the decoder's own mesh, or the closed output
    assert "shared meshes, holes closed by the six-ray vote, placed vertices relaxed (the watertight meshes " \
           "topomesh-reconstruct writes):" in head
    assert "_closed" not in head
    assert (DEFAULT_WEIGHTS.parent.parent / "MODEL_CARD.md").read_text() == card
