"""Read an MCAP file back message by message with `mcap` + `mcap-protobuf-support`."""

from __future__ import annotations

import os
from typing import Any

from pipeline.errors import PipelineError


def read_mcap_messages(path: str | os.PathLike[str]) -> list[tuple[str, str, Any]]:
    """Every message of a protobuf MCAP file as (topic, schema name, decoded message).

    In file order (which is log-time order for files written by `McapSink`).
    A missing, truncated or non-protobuf file raises `PipelineError` naming it.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    out: list[tuple[str, str, Any]] = []
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for schema, channel, _message, decoded in reader.iter_decoded_messages(
                log_time_order=False
            ):
                out.append((channel.topic, schema.name if schema else "", decoded))
    except FileNotFoundError:
        raise PipelineError(f"{path}: MCAP file not found") from None
    except (McapError, EOFError, ValueError, OSError) as e:
        raise PipelineError(f"{path}: unreadable MCAP ({type(e).__name__}: {e})") from None
    return out


def read_mcap_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """The MCAP metadata records, name -> key/value dict (PipelineError if unreadable)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    except FileNotFoundError:
        raise PipelineError(f"{path}: MCAP file not found") from None
    except (McapError, EOFError, ValueError, OSError) as e:
        raise PipelineError(f"{path}: unreadable MCAP ({type(e).__name__}: {e})") from None
