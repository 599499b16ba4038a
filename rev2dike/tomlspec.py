"""Typed readers shared by the input files (scene, campaign, dike): a table with known keys, a number, an integer,
a boolean, a string or one of some choices, a list of numbers, a text/TOML/CSV file, and implausibility warnings.

Each raises :class:`rev2dike.errors.InputError` naming the dotted field, the value and what is allowed, before any
compute; never a Python internal. The rules (issue #22):

* a number is an ``int`` or ``float`` that is finite: a TOML boolean (``true`` is a Python int!), a string
  (``"1.75"``), a list, ``inf`` or ``nan`` is refused;
* an integer is an ``int``: ``30.5`` (and ``30.0``) is refused;
* a boolean is ``true`` or ``false``: ``"yes"``, ``"no"``, ``1`` are refused (no ``bool()`` coercion);
* an unknown key is refused with the allowed ones and, when one is close, "did you mean ...";
* a file that does not exist, is a directory, has too long a name, cannot be read or is not UTF-8 text is refused
  naming the file;
* a value inside the allowed range that is implausible for its unit (a crest width of 4000 m, phi = 0.52 given in
  radians) is kept, and a warning names the key, the value and the plausible range with its unit
  (:func:`plausible`, logger ``rev2dike.input``).
"""

from __future__ import annotations

import difflib
import logging
import math
import tomllib
from pathlib import Path

from rev2dike.errors import InputError, require

log = logging.getLogger("rev2dike.input")

_MISSING = object()


def suggest(word, options) -> str | None:
    """The closest of ``options`` to ``word`` (difflib; case-insensitive first), or None."""
    if not isinstance(word, str):
        return None
    opts = [str(o) for o in options]
    low = {o.lower(): o for o in opts}
    if word.lower() in low and low[word.lower()] != word:
        return low[word.lower()]
    m = difflib.get_close_matches(word, opts, n=1, cutoff=0.6)
    if not m:
        m = difflib.get_close_matches(word.lower(), list(low), n=1, cutoff=0.6)
        m = [low[m[0]]] if m else []
    return m[0] if m else None


def _did_you_mean(word, options) -> str | None:
    s = suggest(word, options)
    return f"did you mean {s!r}?" if s is not None else None


def table(d, name: str, allowed: set[str]) -> dict:
    """``d`` must be a table whose keys are all in ``allowed``; returns it. An unknown key is refused with the
    allowed keys and a "did you mean" when one is close."""
    require(isinstance(d, dict), name, d, "a table")
    unknown = sorted(set(d) - set(allowed))
    if unknown:
        k = unknown[0]
        raise InputError(f"{name}.{k}" if name else k, d[k], "a known key: " + ", ".join(sorted(allowed)),
                         _did_you_mean(k, allowed))
    return d


def _type_hint(v) -> str | None:
    if isinstance(v, bool):
        return "true/false is a boolean, not a number"
    if isinstance(v, str):
        try:
            float(v)
            return "a string: write the number without quotes"
        except ValueError:
            return "a string, not a number"
    if isinstance(v, list):
        return "a list, not a single number"
    if isinstance(v, dict):
        return "a table, not a number"
    if isinstance(v, float) and not math.isfinite(v):
        return "inf and nan are not allowed"
    return None


def _rng(lo, hi, lo_open, hi_open) -> str:
    r = []
    if lo is not None and lo != -math.inf:
        r.append(("> " if lo_open else ">= ") + f"{lo:g}")
    if hi is not None and hi != math.inf:
        r.append(("< " if hi_open else "<= ") + f"{hi:g}")
    return " and ".join(r)


def check_number(v, field: str, lo=None, hi=None, lo_open: bool = False, hi_open: bool = False,
                 integer: bool = False, unit: str | None = None, allowed: str | None = None):
    """``v`` as a finite float (an int with ``integer``) within [lo, hi] (open ends with ``lo_open``/``hi_open``),
    else InputError naming ``field``."""
    what = allowed or (("an integer" if integer else "a finite number")
                       + (" " + _rng(lo, hi, lo_open, hi_open) if _rng(lo, hi, lo_open, hi_open) else "")
                       + (f" ({unit})" if unit else ""))
    ok = isinstance(v, (int, float)) and not isinstance(v, bool)
    if not ok:
        raise InputError(field, v, what, _type_hint(v))
    if not math.isfinite(v):
        raise InputError(field, v, what, "inf and nan are not allowed")
    if integer and not isinstance(v, int):
        raise InputError(field, v, what, f"write {int(v)}, without the decimal point" if float(v).is_integer()
                         else "not a whole number")
    if lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v < hi if hi_open else v <= hi
    require(ok, field, v, what)
    return int(v) if integer else float(v)


def number(d: dict, key: str, name: str, default=None, lo=None, hi=None, lo_open: bool = False,
           hi_open: bool = False, integer: bool = False, unit: str | None = None, allowed: str | None = None,
           plausible_range: tuple | None = None) -> float:
    """``d[key]`` (or ``default``; ``None`` means required) as a finite float (or int) within [lo, hi]
    (open ends with ``lo_open``/``hi_open``). ``plausible_range = (lo, hi[, why])`` warns outside it."""
    v = d.get(key, default)
    full = f"{name}.{key}" if name else key
    if v is None:
        raise InputError(full, None, "a value (required)" if allowed is None else allowed)
    x = check_number(v, full, lo, hi, lo_open, hi_open, integer, unit, allowed)
    if plausible_range is not None and key in d:
        plausible(full, x, *plausible_range, unit=unit)
    return x


def integer(d: dict, key: str, name: str, default=None, lo=None, hi=None, **kw) -> int:
    """``d[key]`` as an int within [lo, hi] (a float, even 30.0, is refused)."""
    return number(d, key, name, default, lo=lo, hi=hi, integer=True, **kw)


def boolean(d: dict, key: str, name: str, default: bool | None = None) -> bool:
    """``d[key]`` as ``true`` or ``false`` (a string "yes"/"no" or a number is refused)."""
    v = d.get(key, default)
    full = f"{name}.{key}" if name else key
    if v is None:
        raise InputError(full, None, "true or false (required)")
    require(isinstance(v, bool), full, v, "true or false",
            "a string, not a boolean: write true or false without quotes" if isinstance(v, str) else None)
    return v


def string(d: dict, key: str, name: str, default=None, choices=None, max_len: int = 200,
           allowed: str | None = None) -> str:
    """``d[key]`` as a non-empty string (of at most ``max_len`` characters, one of ``choices`` when given)."""
    v = d.get(key, default)
    full = f"{name}.{key}" if name else key
    return check_string(v, full, choices, max_len, allowed)


def check_string(v, field: str, choices=None, max_len: int = 200, allowed: str | None = None) -> str:
    if choices is not None:
        what = allowed or "one of " + ", ".join(repr(c) for c in choices)
        if not isinstance(v, str) or v not in choices:
            raise InputError(field, v, what, _did_you_mean(v, choices) if isinstance(v, str) else None)
        return v
    what = allowed or f"a string of 1-{max_len} characters"
    if v is None:
        raise InputError(field, None, what + " (required)")
    require(isinstance(v, str) and 0 < len(v) <= max_len and "\x00" not in v, field,
            v if not isinstance(v, str) or len(v) <= 80 else v[:40] + "..." + f" ({len(v)} characters)", what)
    return v


def numbers(v, field: str, length: int | None = None, min_len: int = 0, lo=None, hi=None, lo_open: bool = False,
            hi_open: bool = False, unit: str | None = None, allowed: str | None = None,
            indexed: bool = True) -> list[float]:
    """A list of finite numbers (``length`` of them, or at least ``min_len``), each within [lo, hi]; a bad element
    is named ``field[i]`` (``field`` when not ``indexed``)."""
    what = allowed or ("a list of " + (f"{length} " if length else "") + "finite numbers"
                       + (" " + _rng(lo, hi, lo_open, hi_open) if _rng(lo, hi, lo_open, hi_open) else "")
                       + (f" ({unit})" if unit else ""))
    require(isinstance(v, list), field, v, what, None if isinstance(v, list) else _type_hint(v))
    require(length is None or len(v) == length, field, v, what, f"{len(v)} values given")
    require(len(v) >= min_len, field, v, what, f"at least {min_len} values")
    return [check_number(x, f"{field}[{i}]" if indexed else field, lo, hi, lo_open, hi_open, unit=unit, allowed=what)
            for i, x in enumerate(v)]


def plausible(field: str, value: float, lo: float, hi: float, why: str | None = None, unit: str | None = None) -> bool:
    """Warn (logger ``rev2dike.input``) when ``value`` is outside the plausible range [lo, hi] of its unit; the
    value is kept. Returns whether it was plausible."""
    if lo <= value <= hi:
        return True
    u = f" {unit}" if unit else ""
    log.warning("%s = %r is implausible: expected about %g-%g%s%s", field, value, lo, hi, u,
                f" ({why})" if why else "")
    return False


# ------------------------------------------------------------------------------------------------ files

def existing_file(path, field: str, allowed: str = "an existing file") -> Path:
    """``path`` must name an existing regular file (a directory, a missing file or a name too long for the file
    system is refused)."""
    require(isinstance(path, (str, Path)) and str(path) != "", field, path, allowed)
    p = Path(path)
    try:
        if p.is_dir():
            raise InputError(field, str(p), allowed, "it is a directory")
        ok = p.is_file()
    except OSError as e:
        raise InputError(field, _short(p), allowed, e.strerror or "cannot be accessed") from None
    require(ok, field, str(p), allowed, "no such file")
    return p


def _short(p) -> str:
    s = str(p)
    return s if len(s) <= 120 else s[:60] + "..." + s[-20:] + f" ({len(s)} characters)"


def read_bytes(path, field: str, allowed: str = "an existing file") -> bytes:
    p = existing_file(path, field, allowed)
    try:
        return p.read_bytes()
    except OSError as e:
        raise InputError(field, _short(p), allowed, e.strerror or "cannot be read") from None


def read_text(path, field: str, allowed: str = "a readable UTF-8 text file") -> str:
    """The text of a UTF-8 file; InputError naming the file when it is missing, a directory, unreadable or not
    UTF-8 (the byte offset and line of the first bad byte)."""
    raw = read_bytes(path, field, allowed)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[:e.start].count(b"\n") + 1
        raise InputError(field, _short(path), allowed,
                         f"byte 0x{raw[e.start]:02x} at line {line} (offset {e.start}) is not UTF-8") from None


def load_toml(path, field: str, what: str = "TOML") -> tuple[dict, str]:
    """(parsed table, text) of a TOML file; InputError naming the file when unreadable or not valid TOML."""
    text = read_text(path, field, f"an existing UTF-8 {what} file")
    return parse_toml(text, field, str(path)), text


def parse_toml(text: str, field: str, value: str = "TOML") -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(field, value, "valid TOML", str(e)) from None


def csv_rows(path, field: str, ncols: int, what: str) -> list[list[float]]:
    """Rows of ``ncols`` finite numbers of a CSV text file (``#`` comments and blank lines skipped); InputError
    naming the file and the first bad line."""
    text = read_text(path, field, what)
    rows = []
    for k, line in enumerate(text.splitlines(), 1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        parts = [x.strip() for x in s.split(",")]
        try:
            row = [float(x) for x in parts]
        except ValueError:
            raise InputError(field, _short(path), what, f"line {k} is not numbers: {line[:60]!r}") from None
        require(len(row) == ncols, field, _short(path), what, f"line {k} has {len(row)} columns, not {ncols}")
        require(all(math.isfinite(x) for x in row), field, _short(path), what, f"line {k} has inf or nan")
        rows.append(row)
    require(len(rows) > 0, field, _short(path), what, "no rows")
    return rows


# ----------------------------------------------------------------------------------------------- writer

def _toml_value(v) -> str:
    import numpy as np

    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        require(math.isfinite(x), "toml", x, "a finite number")
        s = repr(x)
        return s if ("." in s or "e" in s) else s + ".0"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise InputError("toml", type(v).__name__, "str, bool, int, float or a list of them")


def dumps(d: dict) -> str:
    """TOML text of a scene or campaign dict: top-level tables, nested tables (e.g. ``materials.NAME``) and arrays
    of tables (``process``). Floats are written with ``repr``, so parsing gives the same numbers back."""
    out: list[str] = []

    def table(path: str, t: dict) -> None:
        scal = {k: v for k, v in t.items() if not isinstance(v, dict)}
        sub = {k: v for k, v in t.items() if isinstance(v, dict)}
        if scal or not sub:
            out.append(f"[{path}]")
            for k, v in scal.items():
                out.append(f"{k} = {_toml_value(v)}")
            out.append("")
        for k, v in sub.items():
            table(f"{path}.{k}", v)

    for k, v in d.items():
        if isinstance(v, dict):
            table(k, v)
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for x in v:
                out.append(f"[[{k}]]")
                for kk, vv in x.items():
                    out.append(f"{kk} = {_toml_value(vv)}")
                out.append("")
        else:
            raise InputError(f"scene.{k}", v, "a table or an array of tables at the top level")
    return "\n".join(out)
