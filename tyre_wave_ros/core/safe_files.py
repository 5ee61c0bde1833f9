"""Reading user files (parameter YAML, spectrum CSV) safely: bounded size, UTF-8, no YAML aliases.

Every front end (the ``tyre-wave`` CLI, the node's params-file start-up, the
bag tools) reads user files through these two functions, so that a bad file
always gives one :class:`InputFileError` naming the file and what is wrong,
never a ``UnicodeDecodeError`` traceback or minutes of CPU and gigabytes of
memory:

* :func:`open_input_file`: a regular file opened for reading; a FIFO, a
  device, a socket or a folder is refused at once (opening a FIFO would wait
  for a writer forever, reading a device would never end);
* :func:`read_text_file`: at most ``max_bytes`` bytes, strict UTF-8 (a byte
  order mark is allowed), the offset of the first undecodable byte in the error.
* :func:`read_yaml_file`: that text parsed by PyYAML's ``SafeLoader`` with YAML
  1.2 floats (``2.0e5`` is a float, as rcl reads it) and **no aliases**: a
  ``*name`` reference is refused at its line and column.  Aliases are what make
  a "billion laughs" file expand exponentially (nine levels of nine-fold
  aliases are 10^9 nodes from a few hundred bytes); ROS 2 parameter files have
  no use for them, so refusing them costs nothing and bounds the parse to the
  size of the file.  Nesting deeper than :data:`MAX_YAML_DEPTH` is refused too
  (PyYAML's composer is recursive), and so is a key given twice in one
  mapping (PyYAML would keep the last value in silence; the node refuses
  such a file, and so does every other reader).

Standard library and PyYAML (imported on first use) only.
"""

from __future__ import annotations

import functools
import os
import re
import stat
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

from .errors import TyreWaveError

if TYPE_CHECKING:
    import yaml

__all__ = ['MAX_FILE_BYTES', 'MAX_YAML_DEPTH', 'InputFileError', 'file_kind', 'open_input_file', 'read_text_file',
           'read_yaml_file', 'yaml_loader']

#: Default size limit of a user file, bytes.  A whole tyre's parameter file is about 3 kB and a
#: 100 000-bin spectrum CSV about 6 MB.
MAX_FILE_BYTES = 64 * 1024 * 1024

#: Deepest nesting of YAML mappings and sequences accepted (a tyre file nests 3 levels).
MAX_YAML_DEPTH = 64


class InputFileError(TyreWaveError, ValueError):
    """A user file cannot be read, is too large, is not UTF-8 or not acceptable YAML (one line, names the file)."""


def file_kind(mode: int) -> str:
    """Return what a file of ``st_mode`` ``mode`` is, for messages ("a FIFO (named pipe)", "a folder" ...)."""
    kinds = ((stat.S_ISDIR, 'a folder'), (stat.S_ISFIFO, 'a FIFO (named pipe)'), (stat.S_ISCHR, 'a character device'),
             (stat.S_ISBLK, 'a block device'), (stat.S_ISSOCK, 'a socket'))
    return next((text for test, text in kinds if test(mode)), 'not a regular file')


def open_input_file(path: str | Path, what: str = 'file') -> BinaryIO:
    """Open ``path`` for reading (binary) if it is a regular file; refuse anything else at once.

    The file is opened without blocking (``O_NONBLOCK``), so that a FIFO opens
    at once instead of waiting for a writer, and its type is taken from the
    open descriptor (no window between a check and the open).

    Raises
    ------
    InputFileError
        Not a regular file (a FIFO, device, socket or folder: named), or the OS's reason it cannot be opened.
    """
    def refuse(mode: int) -> InputFileError:
        return InputFileError(f'{path}: {what} is {file_kind(mode)}, not a regular file; refused (give a file)')

    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, 'O_NONBLOCK', 0) | getattr(os, 'O_CLOEXEC', 0))
    except OSError as exc:
        try:
            mode = os.stat(path).st_mode        # a socket cannot be opened at all: say what it is
        except OSError:
            mode = stat.S_IFREG
        if not stat.S_ISREG(mode):
            raise refuse(mode) from None
        raise InputFileError(f'{path}: cannot read {what} ({exc.strerror or exc})') from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise refuse(mode)
        os.set_blocking(fd, True)
        return os.fdopen(fd, 'rb')
    except BaseException:
        os.close(fd)
        raise


def read_text_file(path: str | Path, what: str = 'file', max_bytes: int = MAX_FILE_BYTES) -> str:
    """Return the text of ``path``, decoded as strict UTF-8 (optional byte order mark).

    Parameters
    ----------
    path:
        The file.
    what:
        What the file is, for messages ("tyre parameter file", "spectrum CSV").
    max_bytes:
        Largest size accepted, bytes; larger files are refused before being read.

    Raises
    ------
    InputFileError
        Unreadable (the OS reason), too large, or not UTF-8 (the offset of the first bad byte).
    """
    path = Path(path)
    try:
        with open_input_file(path, what) as stream:
            data = stream.read(max_bytes + 1)
    except OSError as exc:
        raise InputFileError(f'{path}: cannot read {what} ({exc.strerror or exc})') from None
    if len(data) > max_bytes:
        size = f'{max_bytes // 1024} kB' if max_bytes < 1 << 20 else f'{max_bytes / (1 << 20):g} MiB'
        raise InputFileError(f'{path}: {what} is larger than {max_bytes} bytes (at most {size}); refused')
    try:
        return data.decode('utf-8-sig')
    except UnicodeDecodeError as exc:
        line = data.count(b'\n', 0, exc.start) + 1
        raise InputFileError(f'{path}: {what} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset '
                             f'{exc.start}, line {line}); save it as UTF-8') from None


@functools.cache
def yaml_loader() -> type[yaml.SafeLoader]:
    """Return the project's one YAML loader: ``SafeLoader``, YAML 1.2 floats, no aliases, bounded depth, unique keys.

    Every YAML the package reads (tyre configs, params files, bag metadata) goes through it.

    PyYAML follows YAML 1.1, where an exponent needs a sign and ``2.0e5`` is a
    string; rcl's parameter parser reads it as a double, and so does this loader.
    """
    import yaml

    class Loader(yaml.SafeLoader):
        _depth = 0

        def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:  # noqa: D102
            # Keys equal as Python sees them (1, 1.0 and true too) would keep only the last value: refused.
            seen: dict[Any, yaml.Node] = {}
            for key_node, _ in node.value:
                if key_node.tag == 'tag:yaml.org,2002:merge':
                    continue     # '<<': merged keys may be overridden, as YAML says
                try:
                    key = self.construct_object(key_node, deep=True)
                    first = seen.setdefault(key, key_node)
                except (TypeError, yaml.YAMLError):
                    continue     # an unhashable key: SafeLoader refuses it below
                if first is not key_node:
                    raise yaml.constructor.ConstructorError(
                        None, None, f'key {key!r} is given twice, first on line {first.start_mark.line + 1}; '
                        'each key may appear once', key_node.start_mark)
            return super().construct_mapping(node, deep)

        # index: the position in a sequence; in a mapping None for a key and the key node for its value.
        def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:  # noqa: D102 (PyYAML API)
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()  # type: ignore[no-untyped-call]  # unannotated in types-PyYAML
                raise yaml.composer.ComposerError(
                    None, None, f'YAML alias *{event.anchor} is not allowed (anchors and aliases are refused in '
                    'parameter files)', event.start_mark)
            self._depth += 1
            try:
                if self._depth > MAX_YAML_DEPTH:
                    raise yaml.composer.ComposerError(
                        None, None, f'nested deeper than {MAX_YAML_DEPTH} levels',
                        self.peek_event().start_mark)  # type: ignore[no-untyped-call]  # as above
                return super().compose_node(parent, index)
            finally:
                self._depth -= 1

    Loader.add_implicit_resolver(
        'tag:yaml.org,2002:float',
        re.compile(r'''^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$''', re.X),
        list('-+0123456789.'))
    return Loader


def parse_yaml_text(text: str, source: str) -> Any:
    """Parse YAML ``text`` with :func:`yaml_loader`; ``source`` names it in errors (a path).

    Raises
    ------
    InputFileError
        Not valid YAML, an alias, or too deep; with line and column (1-based).
    """
    import yaml

    try:
        return yaml.load(text, Loader=yaml_loader())  # noqa: S506 (a SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f':{mark.line + 1}:{mark.column + 1}' if mark is not None else ''
        reason = ' '.join(str(part) for part in (exc.context, exc.problem) if part) or str(exc).splitlines()[0]
        raise InputFileError(f'{source}{where}: not valid YAML ({reason})') from None
    except yaml.YAMLError as exc:
        lines = str(exc).splitlines()
        raise InputFileError(f'{source}: not valid YAML ({lines[0] if lines else type(exc).__name__})') from None
    except RecursionError:
        raise InputFileError(f'{source}: not valid YAML (nested too deeply)') from None


def read_yaml_file(path: str | Path, what: str = 'YAML file', max_bytes: int = MAX_FILE_BYTES) -> Any:
    """Return the document of YAML file ``path``: :func:`read_text_file` then :func:`parse_yaml_text`.

    Raises
    ------
    InputFileError
        Unreadable, too large, not UTF-8, not valid YAML, an alias, or too deep.
    """
    return parse_yaml_text(read_text_file(path, what, max_bytes), str(path))
