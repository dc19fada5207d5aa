"""Every option of every config group composes and instantiates; bad configs fail with clear messages."""

from __future__ import annotations

from pathlib import Path

import hydra
import lightning as L
import pytest
import torch
from hydra.errors import ConfigCompositionException, MissingConfigException
from lightning.pytorch.strategies import DDPStrategy
from omegaconf import OmegaConf

from tests.lit.cfg import compose_cfg
from topomesh.callbacks import GTGuidedPruning, ProgressiveResolution, TeacherForcing
from topomesh.cli.common import CONF_DIR, ConfigError, build, check_config, instantiate_list
from topomesh.cli.eval import CORPUS_TARGET, eval_config
from topomesh.data.corpus import CorpusSource, PyBulletSource
from topomesh.data.datamodule import MeshDataModule
from topomesh.data.sources import DataSourceError, MeshFolderSource, PreparedSource, ProceduralSource
from topomesh.lit import TopoVAE
from topomesh.losses import TopoMeshLoss
from topomesh.remesh.pipeline import Remesher

CONF = Path(CONF_DIR)
GROUPS = ("encoder", "decoder", "latent", "loss", "data", "data/source", "remesher", "callbacks", "trainer",
          "logger", "experiment", "paths", "hydra", "model", "debug")


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml") if not p.stem.startswith("_"))


# the latent generator's experiments and data option (model=latent_flow, data=latents) are tested in
# tests/generation; the loops here build a Topo-VAE
VAE_EXPERIMENTS = [e for e in options("experiment") if not e.startswith("generator_")]
MESH_DATA = [d for d in options("data") if d != "latents"]


@pytest.fixture(scope="module")
def mesh_dir(tmp_path_factory) -> Path:
    from topomesh.data.procedural import write_cad_shapes

    d = tmp_path_factory.mktemp("meshes")
    write_cad_shapes(d, 2, seed=3)
    return d


@pytest.fixture(scope="module")
def prepared_dir(tmp_path_factory, mesh_dir) -> Path:
    from topomesh.data.prepare import PrepareSettings, prepare_dataset

    out = tmp_path_factory.mktemp("prepared")
    prepare_dataset(mesh_dir, out, PrepareSettings(res=16, samples=512), workers=0, progress=False)
    return out


def test_every_group_has_options():
    for g in GROUPS:
        assert options(g), f"conf/{g} has no option"
    assert {"flexi", "flexi_decoupled"} <= set(options("decoder"))
    assert {"procedural", "mesh_folder", "prepared", "thingi10k"} <= set(options("data"))
    assert {"smoke", "demo"} <= set(options("experiment"))
    assert {"wandb", "csv"} <= set(options("logger"))
    assert OmegaConf.is_missing(OmegaConf.load(CONF / "eval.yaml"), "ckpt_path")


@pytest.mark.parametrize("encoder", options("encoder"))
@pytest.mark.parametrize("decoder", options("decoder"))
@pytest.mark.parametrize("latent", options("latent"))
@pytest.mark.parametrize("loss", options("loss"))
def test_model_options_instantiate(tmp_path, encoder, decoder, latent, loss):
    cfg = compose_cfg("train", tmp_path, [f"encoder={encoder}", f"decoder={decoder}", f"latent={latent}",
                                          f"loss={loss}", "data.res=32"])
    check_config(cfg)
    assert cfg.model.encoder.res == 32 and cfg.model.latent.in_channels == cfg.model.encoder.out_channels
    model = hydra.utils.instantiate(cfg.model)
    assert isinstance(model, TopoVAE) and isinstance(model.loss, TopoMeshLoss)
    assert type(model.net.decoder).__name__ == OmegaConf.select(cfg, "model.decoder._target_").rsplit(".", 1)[1]
    opt = model.configure_optimizers()
    assert isinstance(opt, torch.optim.AdamW) and opt.defaults["lr"] == pytest.approx(1e-4)


@pytest.mark.parametrize("remesher", options("remesher"))
def test_remesher_options_instantiate(tmp_path, remesher):
    cfg = compose_cfg("train", tmp_path, [f"remesher={remesher}", "data.res=32"])
    r = hydra.utils.instantiate(cfg.remesher)
    assert isinstance(r, Remesher) and r.distance == remesher
    dm = hydra.utils.instantiate(cfg.data)  # the data module remeshes at data.res with the remesher's settings
    s = dm.settings()
    assert (s.res, s.distance, s.eps) == (32, remesher, r.eps)
    # every remesher setting reaches preparation and its cache key, not only distance and eps
    tuned = compose_cfg("train", tmp_path, [f"remesher={remesher}", "data.res=32", "remesher.crossing_iters=2"])
    t = hydra.utils.instantiate(tuned.data).settings()
    assert t.identity()["remesh"]["crossing_iters"] == 2 and t.identity() != s.identity()


@pytest.mark.parametrize("data", MESH_DATA)
def test_data_options_instantiate(tmp_path, data, mesh_dir, prepared_dir):
    root = {"mesh_folder": [f"data.source.root={mesh_dir}"], "prepared": [f"data.source.root={prepared_dir}"],
            "corpus": [f"paths.meshes_dir={mesh_dir}"]}
    if data in ("pybullet", "corpus"):
        pytest.importorskip("pybullet_data", reason="pybullet is not installed (pip install 'topomesh[pybullet]')")
    cfg = compose_cfg("train", tmp_path, [f"data={data}", "data.res=16", *root.get(data, [])])
    if data == "thingi10k":  # no local copy here (or not even the package): a clear error, no download
        with pytest.raises(Exception, match=r"no local Thingi10K copy|needs the thingi10k package"):
            hydra.utils.instantiate(cfg.data)
        return
    dm = hydra.utils.instantiate(cfg.data)
    assert isinstance(dm, MeshDataModule) and dm.res == 16
    assert isinstance(dm.remesher, Remesher)
    expected = {"procedural": ProceduralSource, "mesh_folder": MeshFolderSource, "prepared": PreparedSource,
                "pybullet": PyBulletSource, "corpus": CorpusSource}[data]
    assert isinstance(dm.source, expected)


@pytest.mark.parametrize("group", ["callbacks", "logger"])
def test_callback_and_logger_options_instantiate(tmp_path, group):
    for opt in options(group):
        cfg = compose_cfg("train", tmp_path, [f"{group}={opt}"])
        objs = instantiate_list(cfg.get(group), group)
        assert all(o is not None for o in objs)
        if group == "logger":
            assert len(objs) == 1 and type(objs[0]).__name__.lower().startswith(opt)
            if opt == "wandb":
                assert objs[0]._offline is True  # never talks to the network by default


@pytest.mark.parametrize("trainer", options("trainer"))
def test_trainer_options_instantiate(tmp_path, trainer):
    cfg = compose_cfg("train", tmp_path, [f"trainer={trainer}"])
    if cfg.trainer.accelerator == "gpu" and not torch.cuda.is_available():
        # composes; a GPU trainer needs a GPU to instantiate: check the rest of it on the CPU
        cfg.trainer.accelerator = "cpu"
        if OmegaConf.select(cfg, "trainer.strategy.process_group_backend") is not None:
            assert cfg.trainer.strategy.process_group_backend == "nccl"
            cfg.trainer.strategy.process_group_backend = "gloo"
    t = hydra.utils.instantiate(cfg.trainer, logger=False, callbacks=[])
    assert isinstance(t, L.Trainer)
    if trainer.startswith("ddp"):
        assert isinstance(t.strategy, DDPStrategy) and t.strategy.process_group_backend == "gloo"
        assert t.num_nodes == cfg.trainer.num_nodes and t.num_devices == cfg.trainer.devices
        assert t.world_size == cfg.trainer.num_nodes * cfg.trainer.devices > 1
    else:
        assert t.world_size == 1


# paper-scale runs (Table 3, the shipped model, its GPU fine-tune) and their resolution; the others: CPU
GPU_EXPERIMENTS = {"overfit": 128, "corpus_vae": 32, "corpus_vae_gpu_aligned_encoder": 64,
                   "corpus_vae_gpu_full_128": 128, "corpus_vae_gpu_encoder_128": 128}
# an hour or minutes a variant
LONG_CPU_EXPERIMENTS = {"corpus_vae_cpu", "corpus_vae_cpu_finetune", "corpus_vae_cpu_64", "corpus_vae_cpu_128",
                        "ablation_cpu", "ablation_cpu_64"}


def meshes_override(tmp_path: Path, request, experiment: str) -> list[str]:
    """``paths.meshes_dir=<the shared meshes>`` for an experiment whose data reads them in place (skips
    where they are absent), else nothing."""
    cfg = compose_cfg("train", tmp_path, [f"experiment={experiment}"])
    if "paths.meshes_dir" not in OmegaConf.to_yaml(cfg.data):
        return []
    return [f"paths.meshes_dir={request.getfixturevalue('shared_meshes')}"]


@pytest.mark.parametrize("experiment", VAE_EXPERIMENTS)
def test_experiments_compose_and_instantiate(tmp_path, request, experiment):
    extra = meshes_override(tmp_path, request, experiment)
    cfg = compose_cfg("train", tmp_path, [f"experiment={experiment}", *extra])
    check_config(cfg)
    if experiment in GPU_EXPERIMENTS:
        assert cfg.trainer.accelerator == "auto" and cfg.data.res == GPU_EXPERIMENTS[experiment]
    else:
        assert cfg.trainer.accelerator == "cpu" and (cfg.trainer.max_steps <= 500 or experiment in LONG_CPU_EXPERIMENTS)
    model = hydra.utils.instantiate(cfg.model)
    dm = hydra.utils.instantiate(cfg.data)
    assert model.net.res == dm.res == cfg.data.res
    if experiment == "smoke":
        assert cfg.data.res == 16 and sum(p.numel() for p in model.parameters()) < 100_000


@pytest.mark.parametrize("experiment", VAE_EXPERIMENTS)
def test_every_experiment_evaluates_with_its_training_overrides(tmp_path, request, experiment):
    """python eval.py experiment=<e> ckpt_path=...: eval.yaml composes with every training experiment and
    eval builds what it composes, with the experiment's data and model settings (no run config here)."""
    extra = meshes_override(tmp_path, request, experiment)
    ckpt = tmp_path / "elsewhere" / "checkpoints" / "last.ckpt"  # no run config beside it: eval's own settings
    ckpt.parent.mkdir(parents=True)
    ckpt.write_bytes(b"")
    overrides = [f"experiment={experiment}", f"ckpt_path={ckpt}", *extra]
    cfg = eval_config(compose_cfg("eval", tmp_path, overrides), overrides)
    train = compose_cfg("train", tmp_path, [f"experiment={experiment}", *extra])
    if train.data.source._target_ == CORPUS_TARGET:  # the one difference: only the test split is remeshed
        assert train.data.source.prepare_splits is None and list(cfg.data.source.prepare_splits) == ["test"]
        cfg.data.source.prepare_splits = None
    for section in ("data", "model", "remesher"):
        assert OmegaConf.to_container(cfg[section], resolve=True) == OmegaConf.to_container(train[section],
                                                                                             resolve=True), section
    dm, model, trainer = build(cfg)
    assert isinstance(dm, MeshDataModule) and isinstance(model, TopoVAE) and isinstance(trainer, L.Trainer)
    assert model.net.res == dm.res == train.data.res
    # the training curriculum is not built for a test run
    assert not any(isinstance(c, (TeacherForcing, GTGuidedPruning, ProgressiveResolution)) for c in trainer.callbacks)


@pytest.mark.parametrize(("name", "extra"), [("train", []), ("train", ["debug=fdr"]), ("eval", [])])
def test_entry_configs_compose(tmp_path, name, extra):
    cfg = compose_cfg(name, tmp_path, [*extra, *(["ckpt_path=x.ckpt"] if name == "eval" else [])])
    assert cfg.model.encoder.res == cfg.data.res
    if extra:
        assert cfg.trainer.fast_dev_run is True and cfg.logger is None


def test_paths_and_hydra_groups_resolve(tmp_path):
    cfg = compose_cfg("train", tmp_path)
    assert Path(cfg.paths.cache_dir) == tmp_path / "cache"
    assert Path(cfg.trainer.default_root_dir) == tmp_path / "run"
    assert cfg.callbacks.model_checkpoint.dirpath == str(tmp_path / "run" / "checkpoints")


# -- bad configs ------------------------------------------------------------------------------------


def test_unknown_option_fails_with_the_available_options(tmp_path):
    with pytest.raises(MissingConfigException, match=r"(?s)Could not find 'decoder/nope'.*flexi_decoupled"):
        compose_cfg("train", tmp_path, ["decoder=nope"])


def test_unknown_key_fails(tmp_path):
    with pytest.raises(ConfigCompositionException, match=r"data\.not_a_key"):
        compose_cfg("train", tmp_path, ["data.not_a_key=1"])


@pytest.mark.parametrize("res", [48, 4, 100])
def test_res_not_power_of_two_fails(tmp_path, res):
    cfg = compose_cfg("train", tmp_path, [f"data.res={res}"])
    with pytest.raises(ConfigError, match=f"data.res must be a power of two.*{res}"):
        check_config(cfg)
    with pytest.raises(ValueError, match="power of two"):
        MeshDataModule(ProceduralSource(1), res=res)


def test_missing_data_folder_fails(tmp_path):
    cfg = compose_cfg("train", tmp_path, ["data=mesh_folder", f"data.source.root={tmp_path / 'missing'}"])
    with pytest.raises(ConfigError, match=r"data\.source\.root: folder not found"):
        check_config(cfg)
    with pytest.raises(DataSourceError, match="mesh folder not found"):
        MeshFolderSource(str(tmp_path / "missing"))
    cfg = compose_cfg("train", tmp_path, ["data=prepared"])
    with pytest.raises(ConfigError, match=r"missing mandatory value data.source.root.*data.source.root=\.\.\."):
        check_config(cfg)


def test_mismatched_encoder_and_decoder_depth_fails(tmp_path):
    cfg = compose_cfg("train", tmp_path, ["model.decoder.channels=[64,32]"])
    with pytest.raises(ConfigError, match=r"encoder downsamples 2 times.*decoder upsamples 1 times"):
        check_config(cfg)


def test_missing_checkpoint_fails(tmp_path):
    cfg = compose_cfg("train", tmp_path, [f"ckpt_path={tmp_path / 'nope.ckpt'}"])
    with pytest.raises(ConfigError, match="checkpoint not found"):
        check_config(cfg)
