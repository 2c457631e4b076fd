"""The plugin API of :mod:`readers`: how a new MCAP encoding is taught to erl-audit.

A *decoder factory* (:data:`DecoderFactory`) is asked once per MCAP channel, with the
channel as an :class:`McapChannel` (topic, message encoding, metadata, schema); it returns a
:class:`ChannelDecoder` when it can read that channel, else ``None`` (those messages are
only counted, never decoded). A decoder is a batch callable (:data:`BatchDecode`): raw
payloads and their int64-ns log times in, numpy columns of one DriveLog channel out
(``t_ns`` included). It raises one of :data:`DECODE_ERRORS` on a payload it cannot read
(the engine then retries the batch message by message and counts what fails), or returns
under :data:`SKIPPED_KEY` how many messages it dropped.

Register a factory with :func:`register_decoder_factory`; the built-in ones (native JSON,
ROS 2 CDR, foxglove, ODE SPaT, mappings) are registered the same way. STYLE.md §7.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

#: What a decoder may raise on a payload it cannot read (the batch is then retried per message).
DECODE_ERRORS: tuple[type[BaseException], ...] = (
    ValueError,
    TypeError,
    KeyError,
    IndexError,
    AttributeError,
    OverflowError,
    struct.error,
)

#: Messages held per channel before they are decoded into columns (bounds memory).
BATCH = 16_384

Columns = dict[str, npt.NDArray[Any]]
I64 = npt.NDArray[np.int64]

#: A batch decoder that drops messages it cannot read returns, under this key, a
#: one-element int64 array with how many it dropped (the engine counts them as
#: undecodable, like messages whose decode raised).
SKIPPED_KEY = "__skipped__"


@dataclass(frozen=True)
class McapSchema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class McapChannel:
    """An MCAP channel as a decoder factory sees it."""

    id: int
    topic: str
    message_encoding: str
    metadata: Mapping[str, str]
    schema: McapSchema | None


#: Batch decode: the raw payloads of one MCAP channel and their log times (int64 ns) ->
#: columns of one DriveLog channel, ``t_ns`` included (one row per message, or several:
#: SPaT explodes its movements). Raise one of :data:`DECODE_ERRORS` on a bad payload.
BatchDecode = Callable[[list[bytes], I64], Columns]


@dataclass(frozen=True)
class ChannelDecoder:
    """What a factory returns for a channel it can read."""

    channel: str  # the DriveLog channel (a key of erl_audit.model.CHANNELS)
    decode: BatchDecode
    name: str = ""  # e.g. "erl_audit json", for the manifest
    #: messages held before a decode call (large messages: fewer, to bound memory)
    batch: int = BATCH
    #: False: the decoder needs the log times only; the scan keeps no payload bytes for it
    #: (``decode`` is then given an empty payload list), e.g. ``erl-audit info``'s counts.
    payloads: bool = True


DecoderFactory = Callable[[McapChannel], ChannelDecoder | None]

#: Factories asked in order; the first that returns a decoder wins.
DECODER_FACTORIES: list[DecoderFactory] = []


def register_decoder_factory(factory: DecoderFactory, *, first: bool = False) -> None:
    """Add a factory (ROS 2, foxglove, ODE SPaT...) to every MCAP read; idempotent."""
    if factory in DECODER_FACTORIES:
        return
    if first:
        DECODER_FACTORIES.insert(0, factory)
    else:
        DECODER_FACTORIES.append(factory)
