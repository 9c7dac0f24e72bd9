"""The one training loop: a run in parts ends exactly where a run in one does; and the shipped training commands,
end to end on a tiny real dataset, write checkpoints that load."""

from __future__ import annotations

import json

import pytest
import torch
from torch import nn

from pytest_wmrobust.training import RunFolder, fit


def tiny(seed: int = 0) -> nn.Module:
    torch.manual_seed(seed)
    return nn.Sequential(nn.Linear(4, 16), nn.Dropout(0.5), nn.Linear(16, 1))  # dropout: the loop's random state


def train(run: RunFolder, model: nn.Module, steps: int, stop_at: int | None = None) -> dict:
    opt = torch.optim.AdamW(model.parameters(), lr=1e-2)
    x = torch.randn(32, 4, generator=torch.Generator().manual_seed(1))

    def loss_at(step: int) -> torch.Tensor:
        if step == stop_at:
            raise KeyboardInterrupt  # the process is killed here
        return model(x + step).pow(2).mean()

    return fit(run, "s", steps, {"m": model}, opt, loss_at, lambda: {"val": float(model(x).mean())}, lr=1e-2,
               warmup=2, every=3)  # fmt: skip


def test_a_run_in_parts_ends_with_the_weights_of_a_run_in_one(tmp_path):
    straight = tiny()
    torch.manual_seed(123)
    train(RunFolder(tmp_path / "a"), straight, 9)
    first, second = tiny(), tiny(seed=5)  # the second process starts from other weights: they come from the state
    torch.manual_seed(123)
    with pytest.raises(KeyboardInterrupt):
        train(RunFolder(tmp_path / "b"), first, 9, stop_at=7)  # saved at step 6, lost step 7
    torch.manual_seed(999)  # another process: its own random state, which the resume replaces
    state = train(RunFolder(tmp_path / "b"), second, 9)
    for a, b in zip(straight.state_dict().values(), state["m"].values(), strict=True):
        assert torch.equal(a, b)
    assert state["step"] == 9 and state["parts"] == 2 and state["seconds"] > 0 and state["precision"] == "fp32"
    log = [json.loads(line) for line in (tmp_path / "b" / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [3, 6, 9]


def test_resuming_in_another_precision_is_refused(tmp_path):
    run = RunFolder(tmp_path / "r")
    train(run, tiny(), 3)
    opt = torch.optim.AdamW(tiny().parameters())
    with pytest.raises(SystemExit, match="trained in fp32 so far; resume it in fp32"):
        fit(run, "s", 6, {"m": tiny()}, opt, lambda s: torch.zeros(()), dict, lr=1e-3, warmup=1, precision="bf16")


def test_bf16_training_steps_and_records_its_precision(tmp_path):
    model = tiny()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-2)
    x = torch.randn(32, 4)
    state = fit(RunFolder(tmp_path / "p"), "s", 3, {"m": model}, opt, lambda s: model(x).pow(2).mean(), dict, lr=1e-2,
                warmup=1, precision="bf16", every=3)  # fmt: skip
    assert state["precision"] == "bf16" and next(model.parameters()).dtype == torch.float32  # autocast, fp32 weights


@pytest.mark.slow
def test_the_training_commands_end_to_end_on_a_tiny_dataset(tmp_path):
    """Real episodes at 32 px; every command of both shipped models; the exported checkpoints load and record how
    they were trained."""
    from pytest_wmrobust.data import collect
    from pytest_wmrobust.models.dinowm import train as dinowm_train
    from pytest_wmrobust.models.lewm import train as lewm_train
    from pytest_wmrobust.wm import load_model

    data = collect("scene-drawer", 4, tmp_path / "data", seed=0, noise=0.1, workers=1, max_steps=60, image_size=32)
    common = ["--data", str(data), "--batch", "4"]
    bf16, fp32 = [*common, "--precision", "bf16"], [*common, "--precision", "fp32"]  # bf16 autocast runs on any CPU
    dinowm_train.main(["encoder", *bf16, "--run", str(tmp_path / "d"), "--steps", "2"])
    dinowm_train.main(["predictor", *bf16, "--run", str(tmp_path / "d"), "--steps", "2", "--rollout", "5"])
    dinowm_train.main(["export", *bf16, "--run", str(tmp_path / "d"), "--out", str(tmp_path / "d.pt")])
    lewm_train.main(["fit", *fp32, "--run", str(tmp_path / "l"), "--steps", "2"])
    lewm_train.main(["export", *fp32, "--run", str(tmp_path / "l"), "--out", str(tmp_path / "l.pt")])
    for spec, path, precision in (("dinowm", tmp_path / "d.pt", "bf16"), ("lewm", tmp_path / "l.pt", "fp32")):
        model = load_model(spec, "scene-drawer", path)
        assert (model.cfg.image_size, model.cfg.patch, model.cfg.tokens) == (32, 8, 16)
        training = model.provenance["training"]
        assert all(s["precision"] == precision and s["parts"] == 1 for s in training.values())
        assert "--image-size 32" in model.provenance["data_command"]
