"""Read a user's YAML file (gains, parameters, lab model) with bounds, in one place.

``yaml.safe_load`` is safe from code execution, not from a file that is merely
hostile or broken: an alias bomb expands to gigabytes (and an error message
that prints the value prints them all), 20,000 nested brackets overflow the
composer's recursion, a 400-digit integer overflows ``float()`` later, a binary
file gives a multi-line reader error, a repeated key silently replaces the
first. :func:`load_yaml` refuses each with one :class:`ConfigError` line
before anything is built:

* more than :data:`MAX_BYTES` bytes, bytes that are not UTF-8 text, NUL bytes,
  a gzip file (named as such);
* aliases (``*name``) whose expansion would exceed :data:`MAX_VALUES` values,
  or nest deeper than :data:`MAX_DEPTH`, or contain themselves: measured on
  the composed nodes, never expanded (PyYAML's own dumper writes aliases for
  shared lists, so plain ones are accepted);
* nesting deeper than :data:`MAX_DEPTH`;
* an integer of more than :data:`MAX_INT_DIGITS` digits (no quantity in these
  files has them; ``float()`` of 400 digits overflows);
* a key given twice in one mapping.

A number written ``1e-3`` (no dot) is read as a number, as YAML 1.2 and every
user read it, not as the text YAML 1.1 makes of it.

The message names the key path where one is known (``schedule[0].K``), else
the line. Python 3.5, standard library + yaml (it runs on the brick: the gains
loader uses it before any motor moves).
"""
import re
import sys

import yaml

from ev3bike.errors import ConfigError

#: The largest file read (a 50-speed gains schedule is ~80 kB).
MAX_BYTES = 1 << 20
#: Mappings and lists nested deeper than this are refused (the files nest 4 deep).
MAX_DEPTH = 40
#: A document standing for more values than this, aliases expanded, is refused (a gains file has ~500).
MAX_VALUES = 100000
#: Integers with more digits than this are refused.
MAX_INT_DIGITS = 20

_INT_TAG = "tag:yaml.org,2002:int"


class _Refused(Exception):
    def __init__(self, key, problem):
        Exception.__init__(self, key, problem)
        self.key = key
        self.problem = problem


class _DepthBound(object):
    """A composer that refuses deep nesting (it composes recursively)."""

    _depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise _Refused("line %d" % (mark.line + 1), "nested more than %d deep" % MAX_DEPTH)
            return yaml.composer.Composer.compose_node(self, parent, index)
        finally:
            self._depth -= 1


class _BoundedLoader(_DepthBound, yaml.SafeLoader):
    """A SafeLoader whose composer refuses deep nesting."""


# YAML 1.1 reads 1e-3 (no dot) as text; every user means the number (YAML 1.2 does too).
_BoundedLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))

#: libyaml's scanner and parser, where PyYAML was built with it (``import yaml`` has imported it)
_CParser = getattr(getattr(yaml, "cyaml", None), "CParser", None) if getattr(yaml, "__with_libyaml__", False) else None

if _CParser is not None:
    class _BoundedCLoader(_DepthBound, yaml.composer.Composer, _CParser, yaml.constructor.SafeConstructor,
                          yaml.resolver.Resolver):
        """libyaml's events, composed into nodes by the same Python composer (the depth bound),
        resolver (the same implicit tags: ``_BoundedLoader``'s table) and constructor as
        :class:`_BoundedLoader`: ~13x faster on a gains file (libyaml scans and parses in C)."""

        yaml_implicit_resolvers = _BoundedLoader.yaml_implicit_resolvers

        def __init__(self, text):
            _CParser.__init__(self, text)
            yaml.composer.Composer.__init__(self)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)
else:
    _BoundedCLoader = None


def _libyaml_version():
    module = sys.modules.get(getattr(_CParser, "__module__", ""))
    try:
        return tuple(module.get_version())
    except (AttributeError, TypeError):
        return (0, 0, 0)


if _CParser is not None and _libyaml_version() >= (0, 2, 5):
    class _ComposingCLoader(_CParser, yaml.constructor.SafeConstructor, yaml.resolver.Resolver):
        """libyaml's composer as well (CParser.get_single_node, in C): the nodes the Python composer
        makes of the same events, about twice as fast, resolved by the same table. Only where
        libyaml bounds the nesting itself (0.2.5 and later refuse more than 1000 levels while
        scanning), so that its recursion is bounded; :func:`_measure` then applies MAX_DEPTH."""

        yaml_implicit_resolvers = _BoundedLoader.yaml_implicit_resolvers

        def __init__(self, text):
            _CParser.__init__(self, text)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)
else:
    _ComposingCLoader = None

# The texts libyaml's path may read (_conservative): printable ASCII and line breaks only (no tab: libyaml
# accepts one after ``key:``, which PyYAML refuses; no BOM, NEL or other non-ASCII: libyaml reads a BOM at a
# line's start or a NEL in a flow as PyYAML does not), no tag (``!``), no directive (``%`` at a line's start),
# and no ``|`` or ``>`` before a line's first ``#`` (a block scalar's header: libyaml reads ``|#`` as ``''``,
# PyYAML refuses it). Found by the session-5 review's token-level fuzz; everything else goes to the pure loader.


#: the bytes a conservative text is made of: line breaks and printable ASCII but ``!`` (0x21)
_PLAIN_BYTES = bytes(bytearray([0x0a, 0x0d, 0x20] + list(range(0x22, 0x7f))))


def _plain_ascii(text):
    """Whether ``text`` is printable ASCII and line breaks only, without a ``!``: what
    ``re.search(r"[^\\n\\r\\x20-\\x7e]|!", text)`` does not find, by two passes in C (its ASCII
    bytes, those left when the plain ones are deleted) instead of the regex engine's scan."""
    try:
        data = text.encode("ascii")
    except UnicodeEncodeError:
        return False
    return not data.translate(None, _PLAIN_BYTES)


def _block_header(text):
    """Whether a line of ``text`` (lines end at ``\\n``) starts with ``%`` or has ``|`` or ``>`` before its
    first ``#``: what ``re.search(r"^%|^[^#\\n]*[|>]", text, re.M)`` finds, by ``str.find`` (the regex
    tries a match at every position).
    The shipped files' comments hold ``|`` and ``>`` (``max |eig|``, ``->``): each is looked at."""
    if text[:1] == "%" or "\n%" in text:
        return True
    for mark in "|>":
        at = text.find(mark)
        while at >= 0:
            if text.find("#", text.rfind("\n", 0, at) + 1, at) < 0:
                return True
            at = text.find(mark, at + 1)
    return False


def _conservative(text):
    return _plain_ascii(text) and not _block_header(text)


def _compose_fast(text):
    """The measured root node of ``text`` through libyaml's parser, or None where that path is not
    taken (no libyaml, a text for the pure-Python loader alone) or says anything but yes.

    It never refuses: a text it does not accept is read again by the pure-Python loader, which
    gives today's verdict and message. On the texts it takes (``_conservative``) it reads what the
    pure-Python loader reads (``tests/onboard/test_safe_yaml_fast.py`` compares the two paths on
    seeded mutations of the shipped files and on random token sequences).
    """
    if _BoundedCLoader is None or not _conservative(text):
        return None
    loader = None
    try:
        loader = (_ComposingCLoader or _BoundedCLoader)(text)
        node = loader.get_single_node()
        if node is not None:
            _measure(node, [], 0, {}, set())
        return node
    except Exception:                  # noqa: any verdict but yes is the pure-Python loader's to give
        return None
    finally:
        if loader is not None:
            loader.dispose()


def _join(path, key):
    if isinstance(key, int):
        return "%s[%d]" % (path, key)
    return "%s.%s" % (path, key) if path else str(key)


def _where(path, node):
    return path or "line %d" % (node.start_mark.line + 1)


def _key_path(keys):
    """The key path (``schedule[0].K``) of ``keys``, its parts from the root (:func:`_measure`'s)."""
    path = ""
    for key in keys:
        path = _join(path, key)
    return path


def _measure(node, keys, depth, memo, active):
    """The number of values ``node`` stands for with every alias expanded (not expanding them).

    An alias is the same node object met again: its size and height are
    remembered (``memo``), so a bomb is measured in linear time. Refuses (with
    the key path where first met) a cycle, nesting deeper than MAX_DEPTH counted
    through aliases, an expansion beyond MAX_VALUES, an integer too long, a
    key given twice. ``keys``: the parts of ``node``'s key path from the root, a
    list that grows and shrinks as the walk goes (the path's text is made for a
    refusal only: a text per node was most of the walk's cost).
    """
    if depth > MAX_DEPTH:
        raise _Refused(_where(_key_path(keys), node), "nested more than %d deep" % MAX_DEPTH)
    key = id(node)
    if key in memo:
        size, height = memo[key]
        if depth + height > MAX_DEPTH:
            raise _Refused(_where(_key_path(keys), node), "nested more than %d deep (through YAML aliases)" % MAX_DEPTH)
        return size, height
    if key in active:
        raise _Refused(_where(_key_path(keys), node), "a YAML alias that contains itself")
    active.add(key)
    size, height = 1, 0
    if isinstance(node, yaml.ScalarNode):
        if node.tag == _INT_TAG:
            digits = sum(1 for c in node.value if c.isdigit())
            if digits > MAX_INT_DIGITS:
                raise _Refused(_where(_key_path(keys), node), "an integer of %d digits is too large" % digits)
    else:
        if isinstance(node, yaml.SequenceNode):
            children = enumerate(node.value)
        else:
            children, seen = [], set()
            for key_node, value_node in node.value:        # every key first, then the values
                name = key_node.value if isinstance(key_node, yaml.ScalarNode) else "?"
                if isinstance(key_node, yaml.ScalarNode):
                    if name in seen:
                        raise _Refused(_join(_key_path(keys), name), "given twice (line %d); give each key once"
                                       % (key_node.start_mark.line + 1))
                    seen.add(name)
                children.append((name, value_node))
        for name, child in children:
            if depth < MAX_DEPTH and type(child) is yaml.ScalarNode and child.tag != _INT_TAG:
                n, h = 1, 0         # the call's answer for it: a scalar not too deep and not an integer
            else:
                keys.append(name)
                n, h = _measure(child, keys, depth + 1, memo, active)
                keys.pop()
            size += n
            height = max(height, h + 1)
            if size > MAX_VALUES:
                raise _Refused(_where(_key_path(keys), node), "expands to more than %d values (YAML aliases?)" % MAX_VALUES)
    active.discard(key)
    memo[key] = (size, height)
    return size, height


_TAG = "tag:yaml.org,2002:"
_SEQ_TAG, _MAP_TAG, _STR_TAG, _FLOAT_TAG = _TAG + "seq", _TAG + "map", _TAG + "str", _TAG + "float"
#: the scalar tags whose SafeConstructor function :func:`_construct` calls as ``construct_object`` does (each a
#: plain function of the node's text, no generator): every implicit scalar tag but the merge and value keys,
#: which SafeConstructor.flatten_mapping acts on (a mapping with one is PyYAML's to construct)
_SCALAR_TAGS = frozenset(_TAG + name for name in ("null", "bool", "int", "float", "str", "timestamp"))
#: the characters of a float's text that SafeConstructor reads as ``sign * float(rest)`` and ``float`` alone
#: reads to the same float (a sign is exact to move: IEEE negation; no ``_``, ``:``, ``.inf`` or ``.nan``)
_DECIMAL = frozenset("0123456789.eE+-")


class _Unplain(Exception):
    """A node :func:`_construct` leaves to PyYAML's constructor."""


def _construct(node, loader, memo):
    """The value SafeConstructor makes of the measured ``node`` (``construct_document``), in one walk.

    For the nodes a file of numbers, strings, lists and mappings is made of: a sequence or mapping of
    the default tag is a new list or dict of its items' values in order (a mapping's keys scalars, none a
    merge or value key); a float written in decimals is ``float()`` of its text; any other scalar of an
    implicit tag is the constructor's own function of the node. A node met again (an alias) is the same
    object, as PyYAML's ``constructed_objects`` gives. Anything else raises :class:`_Unplain` (and any
    error here is PyYAML's to raise): :func:`_values` then gives the document to PyYAML's constructor.
    Cheaper than PyYAML's constructor by what it leaves out: ``construct_object``'s bookkeeping and
    generators per node (docs/sim.md, session 12: the gains file's construction 19.5 -> 10.7 M instructions,
    cachegrind of the pieces of a first ride in turn).
    """
    key = id(node)
    if key in memo:
        return memo[key]
    tag = node.tag
    kind = type(node)
    if kind is yaml.ScalarNode:
        if tag == _FLOAT_TAG and _DECIMAL.issuperset(node.value):
            value = float(node.value)
        elif tag == _STR_TAG:
            value = node.value
        elif tag in _SCALAR_TAGS:
            value = loader.yaml_constructors[tag](loader, node)
        else:
            raise _Unplain(tag)
    elif kind is yaml.SequenceNode and tag == _SEQ_TAG:
        value = memo[key] = []
        value.extend([_construct(child, loader, memo) for child in node.value])
    elif kind is yaml.MappingNode and tag == _MAP_TAG:
        value = memo[key] = {}
        for key_node, value_node in node.value:
            if type(key_node) is not yaml.ScalarNode:        # (PyYAML refuses an unhashable key)
                raise _Unplain(key_node.tag)
            value[_construct(key_node, loader, memo)] = _construct(value_node, loader, memo)
    else:
        raise _Unplain(tag)
    memo[key] = value
    return value


def _values(node, loader):
    """``loader.construct_document(node)``'s value: by :func:`_construct` where it takes the whole
    document, else by PyYAML's constructor itself (its value, or its error)."""
    try:
        return _construct(node, loader, {})
    except Exception:          # noqa: _Unplain, or an error that PyYAML's constructor is to raise as its own
        return loader.construct_document(node)


def read_bytes(path, source=None, what="file"):
    """The bytes of ``path`` (at most :data:`MAX_BYTES` + 1); ConfigError in one line when unreadable."""
    try:
        with open(path, "rb") as f:
            return f.read(MAX_BYTES + 1)
    except (IOError, OSError) as exc:
        raise ConfigError(what, "cannot read %s: %s" % (path, exc.strerror or exc), source or path)


def decode_text(raw, source, what="file"):
    """``raw`` bytes as text (a UTF-8 BOM dropped); ConfigError in one line when they are not text."""
    if len(raw) > MAX_BYTES:
        raise ConfigError(what, "%d bytes: larger than any %s (limit %d)" % (len(raw), what, MAX_BYTES), source)
    if raw[:2] == b"\x1f\x8b":
        raise ConfigError(what, "gzip-compressed: decompress it first (gunzip)", source)
    if b"\0" in raw:
        raise ConfigError(what, "binary (a NUL byte at offset %d), not a text file" % raw.index(b"\0"), source)
    try:
        # "utf-8" and the BOM by hand: the "utf-8-sig" codec is one more module to import at start-up,
        # and its error offsets do not count the BOM
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(what, "not UTF-8 text: byte 0x%02x at offset %d"
                          % (bytearray(raw[exc.start:exc.start + 1])[0], exc.start), source)
    return text[1:] if text[:1] == "\ufeff" else text


#: Texts whose composed and measured nodes are kept (text -> root node): the same file read again
#: (a resident runtime's next ride, a benchmark's or a sweep's rides) is only constructed, which
#: is a small part of reading it (docs/sim.md, session 12: the gains file's construction 10.7 M of its ~80 M).
NODES_KEPT = 4
_NODES = {}


def clear_cache():
    """Forget the texts read: the next read of each parses it again (a cold start, for benchmarks)."""
    _NODES.clear()


def remember(kept, limit, key, value):
    """``kept[key] = value``, ``kept`` emptied first when it holds ``limit`` values; returns ``value``.

    The one rule of a process's kept results (the nodes here, the checked gains and parameters files):
    each keyed on what decides it (a file's text or bytes), so an entry can never be stale, and at
    most ``limit`` of them."""
    if len(kept) >= limit:
        kept.clear()
    kept[key] = value
    return value


def _misfit(node):
    """``line N: 'x' is not a !!bool``: the first scalar (in file order) its tag's constructor cannot read."""
    scalars, stack = [], [node]
    while stack:
        n = stack.pop()
        if isinstance(n, yaml.ScalarNode):
            scalars.append(n)
        elif isinstance(n, yaml.SequenceNode):
            stack.extend(n.value)
        elif isinstance(n, yaml.MappingNode):
            for key_node, value_node in n.value:
                stack.extend((key_node, value_node))
    scalars.sort(key=lambda n: (n.start_mark.line, n.start_mark.column))
    for n in scalars:
        loader = _BoundedLoader("")
        try:
            loader.construct_object(n)
        except (yaml.YAMLError, ValueError, OverflowError, IndexError, KeyError, AttributeError, TypeError):
            return "line %d: %r is not a %s" % (n.start_mark.line + 1, n.value,
                                                 n.tag.replace("tag:yaml.org,2002:", "!!"))
        finally:
            loader.dispose()
    return "a value does not fit its YAML tag"


def load_yaml(raw, source, what="file"):
    """Parse ``raw`` (bytes or text) as YAML with the bounds above; ConfigError naming the key or line."""
    text = decode_text(raw, source, what) if isinstance(raw, bytes) else raw
    if len(text) > MAX_BYTES:
        raise ConfigError(what, "larger than any %s (limit %d characters)" % (what, MAX_BYTES), source)
    loader = None
    try:
        node = _NODES.get(text)
        kept = node is not None
        if not kept:
            node = _compose_fast(text)
            if node is None:
                loader = _BoundedLoader(text)     # its reader refuses control characters here
                node = loader.get_single_node()
                if node is None:
                    return None
                _measure(node, [], 0, {}, set())
        if loader is None:
            loader = _BoundedLoader("")       # measured nodes (kept, or libyaml's): new values
        value = _values(node, loader)
        if not kept:
            # kept once constructed: PyYAML's constructor edits the nodes of a merge key (flatten_mapping) before
            # it refuses one, and the edited nodes of a refused text read again made a value of it
            remember(_NODES, NODES_KEPT, text, node)
        return value
    except _Refused as exc:
        raise ConfigError(exc.key, exc.problem, source)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = "line %d, column %d: " % (where.line + 1, where.column + 1) if where else ""
        problem = getattr(exc, "problem", None) or str(exc).split("\n")[0]
        raise ConfigError("(yaml)", "not valid YAML: %s%s" % (at, problem), source)
    except (ValueError, OverflowError, RecursionError) as exc:
        # The constructors' own limits (a timestamp out of range, a huge exponent): one line.
        raise ConfigError("(yaml)", "unreadable value: %s" % exc, source)
    except (IndexError, KeyError, AttributeError, TypeError):
        # PyYAML's safe constructors raise these, not a YAMLError, for a value its explicit tag does not
        # fit (`a: !!int`, `!!bool x`, `!!timestamp x`): one line naming the value, not a traceback
        raise ConfigError("(yaml)", "unreadable value: %s" % _misfit(node), source)
    finally:
        if loader is not None:
            loader.dispose()
