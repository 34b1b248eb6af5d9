"""Peers run beside pin_nh in the benchmark: MuJoCo on the rolling disk."""
from __future__ import annotations


def mujoco_disk_comparison(results, quick=False):
    return {"skipped": "not yet"}


def markdown_section(peers, results):
    return []
