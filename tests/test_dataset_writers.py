"""One writer per dataset file: a second `dataset generate` on a file that a run is writing is refused at once
(exit 2, naming the holder) instead of replacing the first run's commits; a killed writer leaves no stale lock;
an output that cannot be written (a directory, a path under a file, a read-only directory, /proc, a full disk) is
refused before any compute."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rev2dike.errors import InputError
from rev_sim import campaign as C
from rev_sim import dataset as D

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "examples" / "campaign-tiny.toml"
REV2DIKE = str(Path(sys.executable).parent / "rev2dike")
ENV = {**os.environ, "REV2DIKE_PROGRESS": "0"}


def test_a_second_writer_is_refused_at_once(tmp_path):
    """The lock held by this process; the real CLI in another process: exit 2, the holder named, nothing run."""
    out = tmp_path / "d.h5"
    with D.WriterLock(out):
        t0 = time.time()
        r = subprocess.run([REV2DIKE, "dataset", "generate", str(TINY), "--out", str(out)], cwd=ROOT, env=ENV,
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 2, r.stdout + r.stderr
        assert f"pid {os.getpid()}" in r.stderr and "no other run is writing" in r.stderr, r.stderr
        assert not out.exists() and "campaign tiny" not in r.stdout  # refused before any case ran
        # a --resume by another process is refused the same way (its clean-up would delete our temporary file)
        ours = tmp_path / f".d.h5.tmp-{os.getpid()}-live"
        ours.write_bytes(b"a commit in progress")
        out.write_bytes(b"")
        r = subprocess.run([REV2DIKE, "dataset", "generate", str(TINY), "--out", str(out), "--resume"], cwd=ROOT,
                           env=ENV, capture_output=True, text=True, timeout=300)
        assert r.returncode == 2 and "being written by" in r.stderr, r.stderr
        assert ours.exists()
        assert time.time() - t0 < 120
    assert not D.lock_path(out).exists()  # released and removed on exit


def test_a_killed_writer_leaves_no_stale_lock(tmp_path):
    out = tmp_path / "k.h5"
    code = ("import sys, time; from rev_sim.dataset import WriterLock\n"
            f"with WriterLock({str(out)!r}):\n    print('locked', flush=True); time.sleep(600)\n")
    p = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "locked"
        with pytest.raises(InputError, match=f"pid {p.pid}"):
            with D.WriterLock(out):
                pass
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
    finally:
        p.kill()
    assert D.lock_path(out).exists()  # the file stays, the kernel's lock is gone with the process
    with D.WriterLock(out) as lk:
        assert f"pid {os.getpid()}" in lk.file.read_text()


def test_outputs_that_cannot_be_written_are_refused_before_compute(tmp_path, monkeypatch):
    a_file = tmp_path / "f.txt"
    a_file.write_text("x")
    with pytest.raises(InputError, match="it is a directory"):
        D.check_output(tmp_path)
    with pytest.raises(InputError, match="is a file"):
        D.check_output(a_file / "sub" / "d.h5")
    with pytest.raises(InputError, match="--out"):
        D.check_output("/proc/rev2dike-test/d.h5")
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        with pytest.raises(InputError, match="not writable"):
            D.check_output(ro / "d.h5")
    # a full disk: less room than two copies of the file plus the estimate
    big = tmp_path / "big.h5"
    big.write_bytes(b"\0" * 4096)
    real = shutil.disk_usage

    def full(p):
        return real(p)._replace(free=8000)

    monkeypatch.setattr(shutil, "disk_usage", full)
    with pytest.raises(InputError, match="MiB free"):
        D.check_output(big)
    D.check_output(tmp_path / "small.h5")  # 0 bytes needed, 8000 free
    # the campaign runner checks before it runs anything
    ran = []
    monkeypatch.setattr(C, "run_case", lambda *a, **k: ran.append(a))
    with pytest.raises(InputError, match="MiB free"):
        C.run_campaign(C.load_campaign(TINY), tmp_path / "c.h5", log=lambda m: None)
    assert not ran and not (tmp_path / "c.h5").exists()
