"""``compile=default``: the trainer's compiled update computes what the eager one does (CPU)."""

import tempfile
from pathlib import Path

import pytest
import torch
from conftest import tiny_run

from torchrl_robust.config import compose_config
from torchrl_robust.trainers.trainer import Trainer

SMALL = [*tiny_run(cells=(32, 32), batch=16), "logger=none"]


@pytest.mark.parametrize("algo", ["ear_ddpg", "ear_sac"])
def test_compiled_ear_update_matches_eager(algo):
    """The EAR algorithms are the hardest case: the vertex search runs inside the compiled loss (EAR-SAC's
    on the twins' minimum at a reparameterised sample: inductor draws the sample with eager's generator
    under ``fallback_random``, so the same seed gives the same draws)."""
    from torch._inductor import config as inductor

    with inductor.patch(fallback_random=True):  # (monkeypatch's undo deletes a config module's key)
        _compiled_matches_eager(algo)


def _compiled_matches_eager(algo: str) -> None:
    eager = Trainer(compose_config([f"algo={algo}", *SMALL]), Path(tempfile.mkdtemp()))
    compiled = Trainer(compose_config([f"algo={algo}", "compile=default", *SMALL]), Path(tempfile.mkdtemp()))
    compiled.loss.load_state_dict(eager.loss.state_dict())  # same networks and targets
    assert compiled._compute_losses is not compiled._losses  # really compiled
    data = eager.env.rollout(64, break_when_any_done=False).reshape(-1)
    before = [p.detach().clone() for p in eager.loss.parameters()]
    for step in range(3):
        idx = torch.randint(0, 64, (16,), generator=torch.Generator().manual_seed(step))
        torch.manual_seed(step)
        out_eager = eager.update(data[idx].clone())
        torch.manual_seed(step)
        out_compiled = compiled.update(data[idx].clone())
        for key in ("loss_value", "loss_actor", "q_pred"):
            torch.testing.assert_close(out_compiled[key], out_eager[key], rtol=1e-4, atol=1e-6)
    for p_eager, p_compiled in zip(eager.loss.parameters(), compiled.loss.parameters(), strict=True):
        torch.testing.assert_close(p_compiled, p_eager, rtol=1e-4, atol=1e-6)
    assert any(
        not torch.equal(p, p0) for p, p0 in zip(eager.loss.parameters(), before)
    )  # the steps moved them
    assert compiled.state.actor_updates == eager.state.actor_updates == 3
