"""The local cluster's one file outside its folder, /run/slurm/conf: a link left by a cluster killed outright
(its `stop` never ran, as when CI or a user SIGKILLs pytest) must not stop every later cluster from
starting, while a living cluster's link, or a link that is not a demcross cluster's, is kept.
Pure: the link is redirected into tmp_path."""

from __future__ import annotations

import os
import subprocess
import time

import pytest

from demcross.workflows import localcluster
from demcross.workflows.localcluster import TAG, clear_stale_configless_link


@pytest.fixture
def link(tmp_path, monkeypatch):
    path = tmp_path / "run" / "slurm" / "conf"
    path.parent.mkdir(parents=True)
    monkeypatch.setattr(localcluster, "CONFIGLESS_LINK", path)
    return path


def cluster_folder(tmp_path, name="demcross-slurm-abc123"):
    root = tmp_path / name
    (root / "etc").mkdir(parents=True)
    return root


def test_a_dead_clusters_link_is_removed(tmp_path, link):
    link.symlink_to(cluster_folder(tmp_path) / "etc")
    assert clear_stale_configless_link() is True
    assert not link.is_symlink()
    assert clear_stale_configless_link() is False  # nothing left to clear


def test_a_living_clusters_link_is_kept(tmp_path, link):
    root = cluster_folder(tmp_path)
    link.symlink_to(root / "etc")
    process = subprocess.Popen(["sleep", "30"], env={**os.environ, TAG: str(root)})
    try:
        # Popen returns once the exec has begun, before the kernel has laid out the new environment that
        # /proc/PID/environ reads (a miss at load 3 in a full suite): wait until the cluster's process shows
        deadline = time.monotonic() + 10
        while process.pid not in localcluster.processes_of(root):
            assert time.monotonic() < deadline, "the tagged process never showed its environment"
            time.sleep(0.01)
        assert clear_stale_configless_link() is False
        assert link.is_symlink()
    finally:
        process.kill()
        process.wait()
    assert clear_stale_configless_link() is True


def test_a_link_that_is_not_a_demcross_clusters_is_kept(tmp_path, link):
    link.symlink_to(cluster_folder(tmp_path, "someone-elses-slurm") / "etc")
    assert clear_stale_configless_link() is False
    assert link.is_symlink()
