"""The registry's topics as a bag names them (no ROS imports): inputs and outputs of a monitor in the
root namespace, the node speaking as ``monitor.RESULTS_NODE_NAME``."""

from __future__ import annotations

from typing import Mapping

from ..monitor import INPUTS, OUTPUTS, InputChannel

__all__ = ["input_topic", "DEFAULT_INPUT_TOPICS", "RESULTS_TOPICS", "HOP_MONITOR_TOPICS"]


def input_topic(channel: InputChannel) -> str:
    """An input's topic in a bag: its relative topic in the root namespace ("speed" -> "/speed")."""
    return "/" + channel.topic


DEFAULT_INPUT_TOPICS: Mapping[str, str] = {ch.name: input_topic(ch) for ch in INPUTS}  # input name -> topic
RESULTS_TOPICS: tuple[str, ...] = tuple(ch.resolved() for ch in OUTPUTS)  # OUTPUTS' topics, in their order
HOP_MONITOR_TOPICS: frozenset[str] = frozenset(DEFAULT_INPUT_TOPICS.values()) | frozenset(RESULTS_TOPICS)
