"""Reading files a user names without trusting them, ROS-free: every loader of the suite
(parameter files, trajectory files, a bag's side files, ``--params-file`` before ROS parses
it) reads through here.

- Regular files only: a FIFO, a device or a directory is refused before it is opened for
  reading (a FIFO would block, ``/dev/zero`` never ends).
- A size limit per kind of file, checked on the open file and while reading.
- YAML without aliases (an alias bomb expands a kilobyte into gigabytes), nested at most
  :data:`MAX_DEPTH` deep, every key at most once, numbers as YAML 1.2 reads them.
- ``.npz`` members checked by their header's shape and type before any is decompressed.
"""

from __future__ import annotations

import io
import os
import re
import stat
import zipfile
from pathlib import Path
from typing import Any

import yaml

MAX_PARAMETER_FILE = 1 << 20  # [bytes] a YAML parameter file: the shipped ones are 4-6 kB
MAX_TRAJECTORY_FILE = 16 << 20  # [bytes] a trajectory .npz: the optimizer's are 0.1-0.3 MB
MAX_SIDE_FILE = 16 << 20  # [bytes] JSON or YAML next to a bag or a run (counts, metadata)
MAX_DEPTH = 32  # nesting of a YAML document (a ROS parameter file needs 4)
MAX_ARRAY_ELEMENTS = 1 << 22  # per .npz member: 4 M numbers (a trajectory holds about 2000)


class UnsafeFileError(ValueError):
    """A file refused before (or while) it was read: not regular, too large, too deep."""


def read_bounded(path: str | Path, limit: int, what: str = "file") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes; otherwise UnsafeFileError
    naming the file and why (nothing is read from a FIFO or a device)."""
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as e:
        raise UnsafeFileError(f"{path}: cannot read {what}: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise UnsafeFileError(f"{path}: cannot read {what}: {kind} (a FIFO, device or socket)")
    if st.st_size > limit:
        raise UnsafeFileError(
            f"{path}: {what} of {st.st_size} bytes is over the limit of {limit} bytes"
        )
    # O_NONBLOCK: should the path have been swapped for a FIFO since the stat, open does not
    # wait for a writer; fstat then refuses it.
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as e:
        raise UnsafeFileError(f"{path}: cannot read {what}: {e.strerror or e}") from None
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise UnsafeFileError(f"{path}: cannot read {what}: not a regular file")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise UnsafeFileError(f"{path}: {what} grew over the limit of {limit} bytes")
    return data


def read_text_bounded(path: str | Path, limit: int, what: str = "file") -> str:
    data = read_bounded(path, limit, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise UnsafeFileError(f"{path}: not a text file (not UTF-8 at byte {e.start})") from None


class StrictLoader(yaml.SafeLoader):
    """YAML as a parameter file needs it: no aliases, at most :data:`MAX_DEPTH` levels, a key
    given twice is an error (not "the last wins"), and numbers read as YAML 1.2 reads them
    (``7e3`` is 7000.0, not a string)."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, f"alias *{event.anchor}: aliases are not allowed", event.start_mark
            )
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(
                    None,
                    None,
                    f"nested more than {MAX_DEPTH} levels deep",
                    self.peek_event().start_mark,
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _value in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                dup = key in seen
            except TypeError:  # an unhashable key (a list): the mapping refuses it below
                continue
            if dup:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} given twice", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)"
        r"|\.[0-9_]+(?:[eE][-+][0-9]+)?"
        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
    ),
    list("-+0123456789."),
)


def load_yaml(text: str, source: str) -> Any:
    """One YAML document through :class:`StrictLoader`; UnsafeFileError naming ``source``."""
    try:
        return yaml.load(text, Loader=StrictLoader)  # a SafeLoader: no arbitrary objects
    except (yaml.YAMLError, ValueError, RecursionError) as e:  # ValueError: a 4300-digit int
        raise UnsafeFileError(f"{source}: not valid YAML: {e}") from None


def load_yaml_file(path: str | Path, limit: int = MAX_PARAMETER_FILE, what="YAML file") -> Any:
    return load_yaml(read_text_bounded(path, limit, what), str(path))


def checked_npz(path: str | Path, limit: int = MAX_TRAJECTORY_FILE, max_elements=None):
    """The members of an ``.npz`` as a dict of arrays, each member's header (shape, type)
    read first: object arrays and members of more than ``max_elements`` elements (default
    :data:`MAX_ARRAY_ELEMENTS`) are refused before anything is decompressed."""
    import numpy as np

    max_elements = MAX_ARRAY_ELEMENTS if max_elements is None else max_elements
    data = read_bounded(path, limit, "trajectory file")
    try:
        z = zipfile.ZipFile(io.BytesIO(data))
        out = {}
        for info in z.infolist():
            name = info.filename.removesuffix(".npy")
            with z.open(info) as f:
                major, _minor = np.lib.format.read_magic(f)
                if major == 1:
                    shape, _order, dtype = np.lib.format.read_array_header_1_0(f)
                else:
                    shape, _order, dtype = np.lib.format.read_array_header_2_0(f)
                n = int(np.prod(shape, dtype=np.int64)) if shape else 1
                if dtype.hasobject:
                    raise UnsafeFileError(f"{path}: member '{name}' holds Python objects")
                if n > max_elements or n * dtype.itemsize > 8 * max_elements:
                    raise UnsafeFileError(
                        f"{path}: member '{name}' of shape {shape} holds {n} elements, over the "
                        f"limit of {max_elements}"
                    )
            with z.open(info) as f:
                out[name] = np.lib.format.read_array(f, allow_pickle=False)
        return out
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        if isinstance(e, UnsafeFileError):
            raise
        raise UnsafeFileError(f"{path}: not a readable .npz file: {e}") from None
