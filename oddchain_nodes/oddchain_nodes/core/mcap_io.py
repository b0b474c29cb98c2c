"""MCAP recordings of a run: writing raw CDR messages, reading them back, recovering truncated files.

Pure: the ``mcap`` and ``mcap-ros2-support`` libraries only, no rclpy. The recorder node is a thin
shell that hands this module serialized messages as rclpy delivers them (``raw=True``).

File layout, as a ROS 2 user's tools expect it (Foxglove, ``ros2 bag``, the ``mcap`` CLI, rosbags):

* profile ``ros2``; one schema per message type, encoding ``ros2msg``, whose data is the full
  message definition: the type's own ``.msg`` text, then each dependency after a line of 80 ``=``
  and ``MSG: pkg/Type`` (the rosbag2 convention); channels with message encoding ``cdr``.
* log time = when the recorder received the message, publish time = the publisher's source
  timestamp (both ns since the Unix epoch); sequence = the publisher's sequence number.
* chunks compressed with zstd (default), lz4 or none, and closed every ``chunk_seconds`` of wall
  time (default 1 s) or ``chunk_bytes``, whichever comes first; each closed chunk is flushed to
  the file (and fsynced), so a recorder killed with SIGKILL loses at most the chunk in progress.
* metadata records: ``oddchain_run`` (scenario, every parameter, git revision, seed; written first)
  and ``oddchain_recording`` (per-topic counts and losses; written at the end).

:func:`read_recording` reads sequentially (no index needed), so a file without its summary (a
recorder killed with SIGKILL) still reads up to its last complete chunk; the result says so.
"""
from __future__ import annotations

import json
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Optional

from sim_bridge.topic_names import STATE_TOPIC

SEPARATOR = '=' * 80
PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
              'uint32', 'int64', 'uint64', 'string', 'wstring'}
COMPRESSIONS = ('zstd', 'lz4', 'none')


class RecordingError(ValueError):
    """A file that is not a readable recording (missing, empty, not MCAP)."""


# ---------------------------------------------------------------- message definitions
def _field_type(line: str) -> Optional[str]:
    """The non-primitive type a .msg line refers to (``pkg/Type``), or None."""
    line = line.split('#', 1)[0].strip()
    if not line:
        return None
    tokens = line.split()
    if len(tokens) < 2 or '=' in tokens[1] or (len(tokens) > 2 and tokens[2].startswith('=')):
        return None                          # a constant (TYPE NAME=VALUE)
    base = re.sub(r'\[.*\]$', '', tokens[0])
    base = re.sub(r'<=\d+$', '', base)
    if base in PRIMITIVES:
        return None
    return base


def message_definition(type_name: str, find_msg: Callable[[str, str], Path]) -> str:
    """Full ros2msg definition of ``pkg/msg/Type`` with its dependencies (depth first, each once).

    ``find_msg(package, Type)`` returns the path of that type's ``.msg`` file.
    """
    pkg, _, name = _split_type(type_name)
    text = find_msg(pkg, name).read_text()
    parts = [text.rstrip('\n')]
    seen = {f'{pkg}/{name}'}

    def visit(owner_pkg: str, body: str) -> None:
        for line in body.splitlines():
            ref = _field_type(line)
            if ref is None:
                continue
            if '/' not in ref:
                ref = 'std_msgs/Header' if ref == 'Header' else f'{owner_pkg}/{ref}'
            dpkg, _, dname = _split_type(ref)
            key = f'{dpkg}/{dname}'
            if key in seen:
                continue
            seen.add(key)
            dep = find_msg(dpkg, dname).read_text()
            parts.append(f'{SEPARATOR}\nMSG: {key}\n{dep.rstrip()}')
            visit(dpkg, dep)

    visit(pkg, text)
    return '\n'.join(parts) + '\n'


def _split_type(type_name: str) -> tuple[str, str, str]:
    bits = type_name.split('/')
    if len(bits) == 3:
        return bits[0], bits[1], bits[2]
    if len(bits) == 2:
        return bits[0], 'msg', bits[1]
    raise ValueError(f'type name = {type_name!r} is not allowed: expected pkg/msg/Type')


def share_dir_finder(share_dirs: Iterable[Path]) -> Callable[[str, str], Path]:
    """``find_msg`` for :func:`message_definition` that looks in ``<share>/<pkg>/msg/<Type>.msg``."""
    dirs = [Path(d) for d in share_dirs]

    def find(pkg: str, name: str) -> Path:
        for d in dirs:
            p = d / pkg / 'msg' / f'{name}.msg'
            if p.is_file():
                return p
        raise FileNotFoundError(f'no definition of {pkg}/msg/{name} under {", ".join(map(str, dirs))}')
    return find


# ---------------------------------------------------------------- writing
@dataclass
class TopicStats:
    """Counts of one topic; losses from gaps in each publisher's sequence numbers."""
    type_name: str
    messages: int = 0
    bytes: int = 0
    lost: int = 0                      # gaps between consecutive sequence numbers of one publisher
    before_first: int = 0              # published before the recorder's first message of that publisher
    publishers: int = 0
    _last_seq: dict = field(default_factory=dict, repr=False)

    def count(self, size: int, publisher: Any, seq: Optional[int]) -> None:
        self.messages += 1
        self.bytes += size
        if seq is None or seq <= 0:
            return
        last = self._last_seq.get(publisher)
        if last is None:
            self.publishers += 1
            self.before_first += seq - 1
        elif seq > last + 1:
            self.lost += seq - last - 1
        self._last_seq[publisher] = max(seq, last or 0)

    def as_dict(self) -> dict:
        return {'type': self.type_name, 'messages': self.messages, 'bytes': self.bytes, 'lost': self.lost,
                'before_first': self.before_first, 'publishers': self.publishers}


class McapRecorder:
    """Writes serialized CDR messages to an MCAP file; crash-safe to the last closed chunk."""

    def __init__(self, path: Path | str, compression: str = 'zstd', chunk_seconds: float = 1.0,
                 chunk_bytes: int = 8 * 2 ** 20, fsync: bool = True):
        from mcap.writer import CompressionType, Writer
        if compression not in COMPRESSIONS:
            raise ValueError(f'compression = {compression!r} is not allowed: one of {", ".join(COMPRESSIONS)}')
        if not chunk_seconds > 0:
            raise ValueError(f'chunk_seconds = {chunk_seconds!r} is not allowed: > 0')
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, 'wb')
        kind = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4, 'none': CompressionType.NONE}
        self._w = Writer(self._fh, chunk_size=chunk_bytes, compression=kind[compression])
        self._w.start(profile='ros2', library='oddchain-recorder')
        self.chunk_seconds = float(chunk_seconds)
        self.fsync = fsync
        self.compression = compression
        self._schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.stats: dict[str, TopicStats] = {}
        self.last_data: dict[str, bytes] = {}           # newest message per topic
        self.first_data: dict[str, bytes] = {}          # first message per topic
        self._chunk_started: Optional[float] = None
        self.chunks_flushed = 0
        self.first_log_ns: Optional[int] = None
        self.last_log_ns: Optional[int] = None
        self.closed = False

    def add_topic(self, topic: str, type_name: str, definition: str, qos_yaml: str = '') -> int:
        if topic in self.channels:
            return self.channels[topic]
        sid = self._schemas.get(type_name)
        if sid is None:
            sid = self._w.register_schema(name=type_name, encoding='ros2msg', data=definition.encode())
            self._schemas[type_name] = sid
        meta = {'offered_qos_profiles': qos_yaml} if qos_yaml else {}
        cid = self._w.register_channel(topic=topic, message_encoding='cdr', schema_id=sid, metadata=meta)
        self.channels[topic] = cid
        self.stats[topic] = TopicStats(type_name)
        return cid

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int,
              sequence: Optional[int] = None, publisher: Any = None) -> None:
        cid = self.channels[topic]
        self._w.add_message(channel_id=cid, log_time=log_time_ns, data=data, publish_time=publish_time_ns,
                            sequence=int(sequence or 0) & 0xFFFFFFFF)
        self.stats[topic].count(len(data), publisher, sequence)
        self.last_data[topic] = data
        if topic not in self.first_data:
            self.first_data[topic] = data
        if self.first_log_ns is None:
            self.first_log_ns = log_time_ns
        self.last_log_ns = log_time_ns
        if self._chunk_started is None:
            self._chunk_started = time.monotonic()

    def poll(self) -> None:
        """Close the chunk in progress once it is ``chunk_seconds`` old (call this often)."""
        if self._chunk_started is not None and time.monotonic() - self._chunk_started >= self.chunk_seconds:
            self.flush()

    def flush(self) -> None:
        self._w.flush()
        if self.fsync:
            os.fsync(self._fh.fileno())
        self._chunk_started = None
        self.chunks_flushed += 1

    def add_metadata(self, name: str, data: dict[str, Any]) -> None:
        self._w.add_metadata(name, {k: v if isinstance(v, str) else json.dumps(v, default=str)
                                    for k, v in data.items()})
        self._fh.flush()

    def summary(self) -> dict:
        msgs = sum(s.messages for s in self.stats.values())
        return {'path': str(self.path), 'messages': msgs, 'bytes': sum(s.bytes for s in self.stats.values()),
                'lost': sum(s.lost for s in self.stats.values()), 'compression': self.compression,
                'chunk_seconds': self.chunk_seconds,
                'duration_s': ((self.last_log_ns - self.first_log_ns) * 1e-9
                               if self.first_log_ns is not None else 0.0),
                'topics': {t: s.as_dict() for t, s in sorted(self.stats.items())}}

    def close(self, extra: dict | None = None) -> dict:
        """Write the recording's stats as metadata, the summary and the footer; returns the stats."""
        if self.closed:
            return self.summary()
        out = self.summary()
        if extra:
            out.update(extra)
        self.add_metadata('oddchain_recording', {k: v for k, v in out.items()})
        self._w.finish()
        self._fh.flush()
        if self.fsync:
            os.fsync(self._fh.fileno())
        self._fh.close()
        self.closed = True
        return out


# ---------------------------------------------------------------- reading
@dataclass
class RawMessage:
    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


@dataclass
class RecordingContents:
    """What a file holds, read sequentially; ``complete`` is False for a file without its footer."""
    path: Path
    complete: bool
    topics: dict[str, str]                       # topic -> type name
    schemas: dict[str, str]                      # type name -> definition
    messages: list[RawMessage]
    metadata: dict[str, dict[str, str]]
    problem: str = ''                            # why the file ended early, if it did
    _decoders: dict = field(default_factory=dict, repr=False)

    def count(self, topic: str) -> int:
        return sum(1 for m in self.messages if m.topic == topic)

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {t: 0 for t in self.topics}
        for m in self.messages:
            out[m.topic] += 1
        return out

    def decode(self, msg: RawMessage) -> Any:
        dec = self._decoders.get(msg.topic)
        if dec is None:
            from mcap.records import Schema
            from mcap_ros2.decoder import DecoderFactory
            type_name = self.topics[msg.topic]
            schema = Schema(id=len(self._decoders) + 1, name=type_name, encoding='ros2msg',
                            data=self.schemas[type_name].encode())
            dec = DecoderFactory().decoder_for('cdr', schema)
            self._decoders[msg.topic] = dec
        return dec(msg.data)

    def decoded(self, topic: str) -> list[tuple[RawMessage, Any]]:
        return [(m, self.decode(m)) for m in self.messages if m.topic == topic]

    def run_metadata(self) -> dict[str, Any]:
        return _unjson(self.metadata.get('oddchain_run', {}))

    def recording_stats(self) -> dict[str, Any]:
        return _unjson(self.metadata.get('oddchain_recording', {}))

    def describe(self) -> dict[str, Any]:
        """What ``ros2 bag info`` would say of the file: its size and completeness, its time span, the
        messages per topic (type, count, rate, the recorder's loss count) and the run it holds."""
        size = self.path.stat().st_size if self.path.exists() else 0
        times = [m.log_time_ns for m in self.messages]
        t0, t1 = (min(times), max(times)) if times else (0, 0)
        stats = self.recording_stats()
        lost = {t: v.get('lost', 0) for t, v in (stats.get('topics') or {}).items()}
        span = {t: [0, 0, 0] for t in self.topics}      # topic -> [count, first, last log time], one pass
        for m in self.messages:
            s = span[m.topic]
            s[1], s[2] = (m.log_time_ns, m.log_time_ns) if s[0] == 0 else (min(s[1], m.log_time_ns),
                                                                             max(s[2], m.log_time_ns))
            s[0] += 1
        rows = []
        for topic, (n, first, last) in sorted(span.items()):
            rate = (n - 1) / ((last - first) * 1e-9) if n > 1 and last > first else 0.0
            rows.append({'topic': topic, 'type': self.topics[topic], 'messages': n, 'rate_hz': rate,
                         'lost': lost.get(topic)})
        meta = self.run_metadata()
        run = {k: meta[k] for k in ('scenario', 'transport', 'clock', 'seed', 'git_revision', 'command',
                                    'started_unix_s') if k in meta}
        # The run's own clock: a lockstep run goes as fast as DDS allows, so its log times (wall clock)
        # say little of the chain; the first and last state say which simulated span the file holds.
        states = [m for m in self.messages if m.topic == STATE_TOPIC]
        simulated = {}
        if states and self.topics.get(STATE_TOPIC) == 'oddchain_msgs/msg/ChainState':
            first, last = (self.decode(m) for m in (states[0], states[-1]))
            span = last.sim_time - first.sim_time
            simulated = {'first_s': float(first.sim_time), 'last_s': float(last.sim_time), 'states': len(states),
                         'first_tick': int(first.tick), 'last_tick': int(last.tick),
                         # simulated over wall-clock seconds, where the log times are the wall clock
                         'realtime_factor': span / ((states[-1].log_time_ns - states[0].log_time_ns) * 1e-9)
                         if states[-1].log_time_ns > states[0].log_time_ns and meta.get('time_base') != 'sim'
                         and states[0].log_time_ns > 1e18 else None}
        joined = ({k: stats[k] for k in ('first_tick', 'last_tick', 'all_topics_from_tick', 'stopped_because',
                                         'silent_before_end_s', 'problem')
                   if k in stats} if stats.get('attached') else {})
        return {'path': str(self.path), 'bytes': size, 'complete': self.complete, 'problem': self.problem,
                'joined_run': joined,
                'messages': len(self.messages), 'start_unix_s': t0 * 1e-9, 'end_unix_s': t1 * 1e-9,
                'duration_s': (t1 - t0) * 1e-9, 'simulated': simulated, 'topics': rows, 'run': run,
                'schedule': meta.get('schedule', []), 'metadata_records': sorted(self.metadata)}

    def recovered_line(self) -> str:
        if self.complete:
            return ''
        last = max((m.log_time_ns for m in self.messages), default=None)
        first = min((m.log_time_ns for m in self.messages), default=None)
        span = (last - first) * 1e-9 if last is not None else 0.0
        return (f'{self.path}: truncated recording ({self.problem}); recovered {len(self.messages)} messages '
                f'on {len(self.topics)} topics, {span:.2f} s of data')


def _unjson(d: dict[str, str]) -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        try:
            out[k] = json.loads(v)
        except (TypeError, ValueError):
            out[k] = v
    return out


MCAP_MAGIC = b'\x89MCAP0\r\n'


def read_recording(path: Path | str, topics: Optional[set[str]] = None) -> RecordingContents:
    """Read a recording sequentially, keeping the messages of ``topics`` (all when None).

    Raises :class:`RecordingError` with one line for a missing, empty or non-MCAP file. A file that
    ends early (no footer) is returned with ``complete=False`` and everything up to the break.
    """
    from mcap.exceptions import EndOfFile, RecordLengthLimitExceeded
    from mcap.records import Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    path = Path(path)
    if not path.exists():
        raise RecordingError(f'{path}: no such file')
    if path.is_dir():
        raise RecordingError(f'{path}: is a directory, not an MCAP file')
    size = path.stat().st_size
    if size == 0:
        raise RecordingError(f'{path}: empty file (0 bytes), not an MCAP recording')
    with open(path, 'rb') as fh:
        if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise RecordingError(f'{path}: not an MCAP file (no MCAP magic at the start)')
    schemas_by_id: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    out = RecordingContents(path, False, {}, {}, [], {})
    try:
        with open(path, 'rb') as fh:
            for rec in StreamReader(fh, record_size_limit=size).records:
                if isinstance(rec, Schema):
                    schemas_by_id[rec.id] = rec
                    out.schemas[rec.name] = rec.data.decode()
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                    sch = schemas_by_id.get(rec.schema_id)
                    out.topics[rec.topic] = sch.name if sch else ''
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None or (topics is not None and ch.topic not in topics):
                        continue
                    out.messages.append(RawMessage(ch.topic, rec.log_time, rec.publish_time, rec.sequence,
                                                   bytes(rec.data)))
                elif isinstance(rec, Metadata):
                    out.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    out.complete = True
    except Exception as exc:   # a broken tail can fail in many ways (short read, bad length, bad CRC)
        out.problem = f'{type(exc).__name__}: {exc}'.strip().rstrip(':') or type(exc).__name__
        cut_short = isinstance(exc, (EndOfFile, RecordLengthLimitExceeded))
    else:
        cut_short = False
    if not out.complete and not out.problem:
        out.problem = 'no footer'
    if not out.complete and not out.topics and not out.messages:
        if cut_short:       # MCAP's magic, then a record longer than the rest of the file
            raise RecordingError(f'{path}: an MCAP recording cut short before anything in it can be read: '
                                 f'it ends ({size} bytes) before its first chunk is whole ({out.problem})')
        raise RecordingError(f'{path}: not a readable MCAP recording ({out.problem})')
    out.messages.sort(key=lambda m: m.log_time_ns)
    return out
