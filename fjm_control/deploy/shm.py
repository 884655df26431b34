"""Fast DDS's files in /dev/shm: which there are, which a live process uses, and removing the ones
a run left behind (the tests' clean-up at the end of a suite, ``fjm bench``'s stall part, and
``fjm run``'s own files as it ends without a teardown)."""

from __future__ import annotations

import os
import pathlib

SHM = pathlib.Path("/dev/shm")
SHM_PREFIXES = ("fastdds_", "fastrtps_", "sem.fastdds_", "sem.fastrtps_")


def shm_entries() -> set[str]:
    """Fast DDS shared-memory files (segments, their locks and semaphores) in /dev/shm now."""
    try:
        return {n for n in os.listdir(SHM) if n.startswith(SHM_PREFIXES)}
    except FileNotFoundError:
        return set()


def shm_in_use(exclude: int | None = None) -> set[str]:
    """Names of /dev/shm files some live process (other than pid ``exclude``) holds open or mapped."""
    used: set[str] = set()
    for proc in pathlib.Path("/proc").iterdir():
        if not proc.name.isdigit() or (exclude is not None and int(proc.name) == exclude):
            continue
        try:
            for fd in (proc / "fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("/dev/shm/"):
                    used.add(target[9:].removesuffix(" (deleted)"))
            for line in (proc / "maps").read_text().splitlines():
                i = line.find("/dev/shm/")
                if i >= 0:
                    used.add(line[i + 9:].removesuffix(" (deleted)"))
        except (OSError, ValueError):
            continue
    return used


def clean_shm(before: set[str], exclude: int | None = None) -> list[str]:
    """Remove the Fast DDS files that appeared since ``before`` and that no live process (other
    than pid ``exclude``: a process about to end without its middleware's teardown) uses: what
    this run's processes left behind; never one that existed before. The names removed."""
    gone = sorted(shm_entries() - before - shm_in_use(exclude))
    for name in gone:
        (SHM / name).unlink(missing_ok=True)
    return gone
