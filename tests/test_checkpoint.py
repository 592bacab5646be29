"""Checkpoints: damage is detected and skipped, nothing executes on load, buffers stay small and exact."""

import errno
import json
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from torchrl_robust.trainers import checkpoint as ckpt_module
from torchrl_robust.trainers.checkpoint import (
    CheckpointError,
    CheckpointManager,
    CheckpointWarning,
    get_rng_state,
    load_buffer,
    save_buffer,
    set_rng_state,
    upgrade_checkpoints,
)

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "docs" / "results" / "hopper-v4-v1" / "record" / "train"


def _buffer(capacity=1000, rows=100, start=0):
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=16)
    if rows:
        obs = torch.arange(start, start + rows, dtype=torch.float32)
        rb.extend(
            TensorDict(
                {"observation": obs[:, None].expand(rows, 11).clone(), "next": {"done": obs[:, None] > 50}},
                [rows],
            )
        )
    return rb


def _state(v):
    return {"v": torch.full((3,), float(v)), "rng": get_rng_state(), "frames": v}


# ---------------------------------------------------------------------- probe 1: a corrupt latest
def test_truncated_latest_state_falls_back_to_the_previous_with_a_warning(tmp_path):
    manager = CheckpointManager(tmp_path)
    manager.save(_state(1), frames=1000)
    latest = manager.save(_state(2), frames=2000)
    with open(latest / "state.pt", "r+b") as f:  # the probe: truncate the newest state.pt
        f.truncate(1000)
    with pytest.warns(CheckpointWarning) as caught:
        state, path = manager.load()
    assert path.name == "checkpoint-000000001000" and state["frames"] == 1 and state["v"][0] == 1
    message = str(caught[0].message)
    assert "checkpoint-000000002000" in message and "state.pt is 1000 bytes" in message


def test_no_valid_checkpoint_is_a_clear_error_naming_each_file(tmp_path):
    manager = CheckpointManager(tmp_path)
    paths = [manager.save(_state(frames), frames=frames) for frames in (1000, 2000)]
    for path in paths:
        (path / "state.pt").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(CheckpointError, match="no usable checkpoint") as err:
        manager.load()
    assert "checkpoint-000000002000: state.pt is" in str(err.value)
    assert "checkpoint-000000001000: state.pt is" in str(err.value)


def test_same_size_damage_is_caught_by_the_hash(tmp_path):
    manager = CheckpointManager(tmp_path)
    manager.save(_state(1), frames=1)
    path = manager.save(_state(2), frames=2)
    data = bytearray((path / "state.pt").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (path / "state.pt").write_bytes(bytes(data))
    with pytest.warns(CheckpointWarning, match="state.pt does not match its SHA-256"):
        assert manager.load()[0]["frames"] == 1


def test_keeps_the_last_two_and_prunes_damaged_ones(tmp_path):
    manager = CheckpointManager(tmp_path)
    for frames in (1, 2, 3):
        manager.save(_state(frames), frames=frames)
    assert [p.name for p in manager.folders()] == ["checkpoint-000000000003", "checkpoint-000000000002"]
    (manager.folders()[1] / "state.pt").write_bytes(b"x")  # the fallback is damaged
    manager.save(_state(4), frames=4)
    # the damaged one cannot be loaded, so it does not count towards keep: 3 stays, 2 goes
    assert [p.name for p in manager.folders()] == ["checkpoint-000000000004", "checkpoint-000000000003"]
    with pytest.raises(ValueError, match="keep=0"):
        CheckpointManager(tmp_path, keep=0)


def test_files_and_folders_are_fsynced_before_the_pointer_swap(tmp_path, monkeypatch):
    events = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(
        os, "fsync", lambda fd: (events.append(os.readlink(f"/proc/self/fd/{fd}")), real_fsync(fd))
    )
    monkeypatch.setattr(
        os, "replace", lambda a, b: (events.append(f"replace {Path(b).name}"), real_replace(a, b))
    )
    CheckpointManager(tmp_path).save(_state(1), frames=1, buffer=_buffer())
    before = events[: events.index("replace latest")]
    for name in ("state.pt", "buffer.pt", "manifest.json"):
        assert any(e.endswith(f".checkpoint-000000000001.tmp/{name}") for e in before), name
    assert before.index("replace checkpoint-000000000001") > max(
        i for i, e in enumerate(before) if e.endswith(".tmp/manifest.json")
    )  # manifest written (and synced) before the folder becomes visible
    assert str(tmp_path) in before[before.index("replace checkpoint-000000000001") + 1 :]  # rename synced
    assert events[-1] == str(tmp_path)  # and the pointer swap too


# ---------------------------------------------------------------------- probe 2: a damaged buffer
def test_truncated_buffer_is_detected_not_loaded_as_zeros(tmp_path):
    manager = CheckpointManager(tmp_path)
    manager.save(_state(1), frames=100, buffer=_buffer(rows=100))
    latest = manager.save(_state(2), frames=200, buffer=_buffer(rows=200))
    with open(latest / "buffer.pt", "r+b") as f:  # the probe: truncate the buffer file to 100 bytes
        f.truncate(100)
    rb = _buffer(rows=0)
    with pytest.warns(CheckpointWarning, match=r"checkpoint-000000000200: buffer.pt is 100 bytes"):
        state, _ = manager.load(rb)
    assert state["frames"] == 1 and len(rb) == 100
    assert torch.equal(rb.storage[:100]["observation"][:, 0], torch.arange(100.0))  # real data, no zeros
    assert manager.load()[0]["frames"] == 2  # evaluation reads no buffer: the newest state is fine
    shutil.rmtree(tmp_path / "checkpoint-000000000100")
    with pytest.raises(CheckpointError, match=r"buffer\.pt is 100 bytes"):
        manager.load(_buffer(rows=0))


# ---------------------------------------------------------------------- probe 3: no code on load
class _Payload:
    """Pickles as a call to ``exec``: what a crafted ``state.pt`` does."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (exec, (f"open({str(self.marker)!r}, 'w').write('ran')",))


def _malicious_checkpoint(root: Path, marker: Path, *, manifest: bool) -> Path:
    folder = root / "checkpoint-000000001000"
    folder.mkdir(parents=True)
    torch.save({"actor": _Payload(marker)}, folder / "state.pt")
    if manifest:  # the attacker writes a matching manifest too
        files = {
            "state.pt": {
                "size": (folder / "state.pt").stat().st_size,
                "sha256": ckpt_module._sha256(folder / "state.pt"),
            }
        }
        (folder / "manifest.json").write_text(json.dumps({"format": 2, "files": files}))
    (root / "latest").write_text(folder.name)
    return folder


def test_a_malicious_pickle_is_refused_without_running(tmp_path):
    marker = tmp_path / "pwned"
    folder = _malicious_checkpoint(tmp_path / "checkpoints", marker, manifest=True)
    with pytest.raises(CheckpointError, match="weights_only=True"):
        CheckpointManager(tmp_path / "checkpoints").load()
    (folder / "manifest.json").unlink()  # as a format-1 checkpoint: the converter refuses it too
    with pytest.raises(CheckpointError, match="refusing to convert"):
        upgrade_checkpoints(tmp_path)
    assert not marker.exists()
    torch.load(folder / "state.pt", weights_only=False)  # the payload is real: unsafe loading runs it
    assert marker.read_text() == "ran"


def test_an_evaluation_checkpoint_cannot_run_code(tmp_path):
    """``checkpoint=<run>`` goes through load_run: it refuses the crafted state.pt too."""
    from omegaconf import OmegaConf

    from torchrl_robust.config import compose_config
    from torchrl_robust.evaluation.grid import load_run

    run = tmp_path / "run"
    marker = tmp_path / "pwned"
    _malicious_checkpoint(run / "checkpoints", marker, manifest=True)
    OmegaConf.save(OmegaConf.structured(compose_config()), run / "config.yaml")
    with pytest.raises(CheckpointError, match="cannot be loaded safely"):
        load_run(run)
    assert not marker.exists()


def test_rng_state_is_plain_and_restores_every_stream(tmp_path):
    state = get_rng_state()
    torch.save(state, tmp_path / "rng.pt")
    draws = (random.random(), np.random.rand(), torch.rand(1))  # noqa: NPY002
    set_rng_state(torch.load(tmp_path / "rng.pt", weights_only=True))
    assert (random.random(), np.random.rand(), torch.rand(1)) == draws  # noqa: NPY002


def _legacy_checkpoint(root: Path, buffer: TensorDictReplayBuffer, frames: int) -> Path:
    """What format 1 wrote: numpy objects in the RNG state, TorchRL's full-capacity ``buffer/`` dump."""
    folder = root / f"checkpoint-{frames:012d}"
    folder.mkdir(parents=True)
    rng = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}  # noqa: NPY002
    torch.save({"actor": {"w": torch.arange(4.0)}, "rng": rng, "frames": frames}, folder / "state.pt")
    buffer.dumps(folder / "buffer")
    (root / "latest").write_text(folder.name)
    return folder


def test_old_checkpoints_name_the_converter_which_makes_them_load_identically(tmp_path):
    run = tmp_path / "run"
    rb = _buffer(capacity=64, rows=100)  # wrapped: 100 rows into 64, cursor at 36
    folder = _legacy_checkpoint(run / "checkpoints", rb, frames=100)
    (folder / "buffer" / "prefetch.pkl").write_bytes(b"never read")  # format 1 unpickled this file
    draws = (random.random(), np.random.rand(), torch.rand(1))  # noqa: NPY002
    manager = CheckpointManager(run / "checkpoints")
    with pytest.raises(CheckpointError, match=r"python -m torchrl_robust\.trainers\.checkpoint --upgrade"):
        manager.load()
    # the command the message names, as a user would type it
    proc = subprocess.run(
        [sys.executable, "-m", "torchrl_robust.trainers.checkpoint", "--upgrade", str(run)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0 and "1 checkpoint(s) converted" in proc.stdout, proc.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["buffer.pt", "manifest.json", "state.pt"]
    again = _buffer(capacity=64, rows=0)
    state, _ = manager.load(again)
    assert torch.equal(state["actor"]["w"], torch.arange(4.0))
    assert len(again) == 64 and again._writer._cursor == rb._writer._cursor == 36
    assert torch.equal(again.storage._storage["observation"], rb.storage._storage["observation"])
    set_rng_state(state["rng"])
    assert (random.random(), np.random.rand(), torch.rand(1)) == draws  # noqa: NPY002


@pytest.mark.skipif(not RECORD.exists(), reason="the study record is not in this checkout")
def test_the_studys_record_loads_verified():
    runs = sorted(RECORD.glob("*/checkpoints"))
    assert len(runs) == 8
    for root in runs:
        state, path = CheckpointManager(root).load()
        assert CheckpointManager(root).verify(path) is None and "actor" in state


# ---------------------------------------------------------------------- probe 5: size and a full disk
def test_buffer_saves_only_filled_rows_and_restores_capacity_cursor_and_sampling(tmp_path):
    rb = _buffer(capacity=500_000, rows=1000)
    save_buffer(rb, tmp_path / "buffer.pt")
    full = rb.storage._storage.bytes()
    assert (tmp_path / "buffer.pt").stat().st_size < full / 100  # 1,000 of 500,000 rows
    again = _buffer(capacity=500_000, rows=0)
    load_buffer(again, tmp_path / "buffer.pt")
    assert again.storage.max_size == 500_000 and len(again) == 1000
    assert (again._writer._cursor, again._writer._write_count) == (1000, 1000)
    torch.manual_seed(0)
    a = rb.sample()
    torch.manual_seed(0)
    assert (again.sample() == a).all()  # the same batches from the same RNG state
    more = TensorDict(
        {"observation": torch.ones(5, 11), "next": {"done": torch.ones(5, 1, dtype=torch.bool)}}, [5]
    )
    rb.extend(more), again.extend(more)  # writes continue at the same cursor
    assert (again.storage[:1005] == rb.storage[:1005]).all()
    with pytest.raises(
        CheckpointError, match=r"capacity 500000, this one has 1000.*optim.buffer_size=500000"
    ):
        load_buffer(_buffer(capacity=1000, rows=0), tmp_path / "buffer.pt")


def test_not_enough_free_space_is_a_clear_error_and_writes_nothing(tmp_path, monkeypatch):
    manager = CheckpointManager(tmp_path)
    manager.save(_state(1), frames=1)
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage._replace(free=1000))
    with pytest.raises(CheckpointError, match=r"not enough disk space.*MB are free"):
        manager.save(_state(2), frames=2, buffer=_buffer())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint-000000000001", "latest"]


class _FullDisk:
    """A file whose writes fail with ENOSPC after ``room`` bytes, as on a full disk."""

    def __init__(self, f, room):
        self.f, self.room = f, room

    def write(self, data):
        if len(data) > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(data)
        return self.f.write(data)

    def __getattr__(self, name):
        return getattr(self.f, name)


def test_a_write_that_hits_a_full_disk_cleans_up_and_keeps_the_previous(tmp_path, monkeypatch):
    manager = CheckpointManager(tmp_path)
    manager.save(_state(1), frames=1)
    real_save = torch.save

    def disk_fills_up(obj, f, *args, **kwargs):
        if isinstance(obj, dict) and "capacity" in obj:  # the buffer file: the disk fills up half-way
            return real_save(obj, _FullDisk(f, 2000), *args, **kwargs)
        return real_save(obj, f, *args, **kwargs)

    monkeypatch.setattr(torch, "save", disk_fills_up)
    with pytest.raises(CheckpointError, match=r"No space left on device.*temporary files were removed"):
        manager.save(_state(2), frames=2, buffer=_buffer())
    monkeypatch.setattr(torch, "save", real_save)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint-000000000001", "latest"]
    assert manager.load()[0]["frames"] == 1


# ---------------------------------------------------------------------- issue 39: kill windows, manifests
def test_a_complete_checkpoint_newer_than_latest_is_used(tmp_path):
    """A kill between the folder's rename and the ``latest`` swap: the complete new folder is loaded."""
    manager = CheckpointManager(tmp_path)
    manager.save(_state(1), frames=1000, buffer=_buffer(rows=100))
    manager.save(_state(2), frames=2000, buffer=_buffer(rows=200))
    (tmp_path / "latest").write_text("checkpoint-000000001000")  # the pointer swap never happened
    rb = _buffer(rows=0)
    state, path = manager.load(rb)  # no warning: nothing was skipped
    assert path.name == "checkpoint-000000002000" and state["frames"] == 2 and len(rb) == 200


def _rewrite_manifest(folder: Path, files: dict) -> None:
    manifest = json.loads((folder / "manifest.json").read_text())
    (folder / "manifest.json").write_text(json.dumps({**manifest, "files": files}))


def test_a_file_the_manifest_does_not_list_is_never_loaded_unchecked(tmp_path):
    manager = CheckpointManager(tmp_path)
    manager.save(_state(1), frames=1000, buffer=_buffer(rows=100))
    latest = manager.save(_state(2), frames=2000, buffer=_buffer(rows=200))
    listed = json.loads((latest / "manifest.json").read_text())["files"]
    # a byte-flipped buffer.pt left out of the manifest: skipped, not loaded
    data = bytearray((latest / "buffer.pt").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (latest / "buffer.pt").write_bytes(bytes(data))
    _rewrite_manifest(latest, {"state.pt": listed["state.pt"]})
    rb = _buffer(rows=0)
    with pytest.warns(
        CheckpointWarning, match=r"002000: manifest.json does not list buffer\.pt \(buffer\.pt is on"
    ):
        state, _ = manager.load(rb)
    assert state["frames"] == 1 and len(rb) == 100
    assert manager.load()[0]["frames"] == 2  # the state alone is listed and checked: evaluation reads it
    shutil.rmtree(tmp_path / "checkpoint-000000001000")
    # files={} with the buffer deleted: neither a resume nor evaluation reads anything
    (latest / "buffer.pt").unlink()
    _rewrite_manifest(latest, {})
    with pytest.raises(CheckpointError, match=r"it holds no replay buffer"):
        manager.load(_buffer(rows=0))
    with pytest.raises(CheckpointError, match=r"manifest.json does not list state\.pt"):
        manager.load()
    # a manifest listing only a path outside the folder: refused, and no file beside it is read
    outside = tmp_path / "elsewhere.pt"
    torch.save({"frames": 3}, outside)
    entry = {"size": outside.stat().st_size, "sha256": ckpt_module._sha256(outside)}
    for name in ("../elsewhere.pt", str(outside)):
        _rewrite_manifest(latest, {name: entry})
        with pytest.raises(CheckpointError, match=r"a path outside the checkpoint folder"):
            manager.load()


def test_a_resume_refuses_a_checkpoint_without_its_buffer_unless_asked(tmp_path):
    manager = CheckpointManager(tmp_path)
    manager.save(_state(1), frames=1000, buffer=_buffer(rows=100))
    manager.save(_state(2), frames=2000)  # no buffer: a resume from it would train another run
    rb = _buffer(rows=0)
    with pytest.warns(CheckpointWarning, match=r"002000: it holds no replay buffer"):
        state, _ = manager.load(rb)
    assert state["frames"] == 1 and len(rb) == 100  # the previous one, with its buffer
    shutil.rmtree(tmp_path / "checkpoint-000000001000")
    with pytest.raises(CheckpointError, match=r"no usable checkpoint.*it holds no replay buffer"):
        manager.load(rb)
    with pytest.warns(
        CheckpointWarning, match=r"checkpoint-000000002000 holds no replay buffer.*EMPTY buffer"
    ):
        state, _ = manager.load(rb, allow_missing_buffer=True)  # asked for: loud, and the buffer is emptied
    assert state["frames"] == 2 and len(rb) == 0
    assert manager.load()[0]["frames"] == 2  # evaluation reads no buffer


def test_upgrade_re_manifests_a_current_checkpoint_that_lost_its_manifest_and_keeps_its_buffer(
    tmp_path, capsys
):
    run = tmp_path / "run"
    manager = CheckpointManager(run / "checkpoints")
    folder = manager.save(_state(1), frames=1000, buffer=_buffer(rows=100))
    buffer_bytes = (folder / "buffer.pt").read_bytes()
    (folder / "manifest.json").unlink()
    with pytest.raises(CheckpointError, match=r"though its files are of the current format") as err:
        manager.load(_buffer(rows=0))
    assert "format 1)" not in str(err.value)
    assert ckpt_module.main(["--upgrade", str(run)]) == 0  # the command the message names
    out = capsys.readouterr().out
    assert "0 checkpoint(s) converted, 1 re-manifested" in out and str(folder) in out
    assert (folder / "buffer.pt").read_bytes() == buffer_bytes  # kept byte for byte, not dropped
    rb = _buffer(rows=0)
    state, _ = manager.load(rb)
    assert state["frames"] == 1 and len(rb) == 100
    assert torch.equal(rb.storage[:100]["observation"][:, 0], torch.arange(100.0))


def test_upgrade_refuses_what_it_cannot_convert_and_changes_nothing(tmp_path):
    # a current-format checkpoint without its manifest whose buffer is damaged: it cannot be vouched for
    manager = CheckpointManager(tmp_path / "a" / "checkpoints")
    folder = manager.save(_state(1), frames=1000, buffer=_buffer(rows=100))
    (folder / "manifest.json").unlink()
    data = bytearray((folder / "buffer.pt").read_bytes())
    data[len(data) // 2] ^= 0xFF  # same size: only the zip's own CRC-32 tells
    (folder / "buffer.pt").write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=r"buffer\.pt fails its zip CRC-32 check.*nothing was changed"):
        upgrade_checkpoints(tmp_path / "a")
    assert sorted(p.name for p in folder.iterdir()) == ["buffer.pt", "state.pt"]
    # a format-1 folder holding a file the converter does not know: not dropped
    legacy = _legacy_checkpoint(tmp_path / "b" / "checkpoints", _buffer(capacity=64, rows=10), frames=10)
    (legacy / "notes.txt").write_text("mine")
    with pytest.raises(CheckpointError, match=r"notes\.txt is not a checkpoint file the converter knows"):
        upgrade_checkpoints(tmp_path / "b")
    assert sorted(p.name for p in legacy.iterdir()) == ["buffer", "notes.txt", "state.pt"]


def test_the_converters_refusal_is_one_line_naming_the_file(tmp_path, capsys):
    marker = tmp_path / "pwned"
    folder = _malicious_checkpoint(tmp_path / "run" / "checkpoints", marker, manifest=False)
    assert ckpt_module.main(["--upgrade", str(tmp_path / "run")]) == 1  # not a traceback
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("error: ")
    assert f"{folder / 'state.pt'} is not a format-1 torchrl_robust checkpoint" in err
    assert not marker.exists() and sorted(p.name for p in folder.iterdir()) == ["state.pt"]


def test_a_checkpoint_newer_than_the_one_saved_is_pruned_not_kept_as_the_fallback(tmp_path):
    manager = CheckpointManager(tmp_path)
    manager.save(_state(1), frames=1000)
    newer = manager.save(_state(2), frames=2000)
    data = bytearray((newer / "state.pt").read_bytes())
    data[len(data) // 2] ^= 0xFF  # same size: it passes the prune's size check
    (newer / "state.pt").write_bytes(bytes(data))
    with pytest.warns(CheckpointWarning):
        assert manager.load()[0]["frames"] == 1
    manager.save(_state(3), frames=1500)  # the resumed run's next checkpoint
    # the damaged, newer one must not count as the fallback (1000 would be deleted for it)
    assert [p.name for p in manager.folders()] == ["checkpoint-000000001500", "checkpoint-000000001000"]


def test_saves_without_pruning_keep_everything_until_retain(tmp_path):
    manager = CheckpointManager(tmp_path)
    for frames in (1, 2, 3):
        manager.save(_state(frames), frames=frames, prune=False)
    assert len(manager.folders()) == 3
    manager.retain(["checkpoint-000000000003", "checkpoint-000000000001"])
    assert [p.name for p in manager.folders()] == ["checkpoint-000000000003", "checkpoint-000000000001"]
    assert not list(tmp_path.glob(".*.tmp"))
