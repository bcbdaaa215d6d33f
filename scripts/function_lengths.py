#!/usr/bin/env python3
"""Report the longest C++ function bodies in dq's library and app code.

    python3 scripts/function_lengths.py [--limit 150] [--top 25] [--fail] [PATH ...]

PATHs (files or folders, default: lib cli deploy trainers under the repository root) are scanned
for .h/.cc files. A function is a brace block at namespace or class level whose head (the text
since the previous `;`, `{` or `}`) has a parameter list and is not a class, struct, union, enum,
namespace, extern block or initialiser; lambdas and local blocks count towards the function they
are in. Its length is the number of lines from the line of its name to its closing brace.
Comments, strings and character literals are skipped, raw strings included.

Prints the `--top` longest and every function over `--limit` lines; exits 1 with `--fail` when
any is over the limit (the CTest check `structure.function_lengths` runs it warn-only).
"""
import argparse
import bisect
import os
import re
import sys

NON_FUNCTION_HEAD = re.compile(r"\b(class|struct|union|enum|namespace)\b|=\s*$")
CONTROL = re.compile(r"^\s*(if|for|while|switch|catch|do|else|try)\b")
MEMBER_INIT = re.compile(r"[:,]\s*[A-Za-z_][\w:<>]*\s*$")
NAME = re.compile(r"((?:[A-Za-z_]\w*::)*(?:operator\s*(?:\(\)|[^\s(]+)|~?[A-Za-z_]\w*))\s*(?:<[^()]*>)?\s*$")


def strip_code(text):
    """Text with comments, strings and char literals blanked (newlines kept)."""
    out = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "#" and (i == 0 or text[i - 1] == "\n" or text[:i].rsplit("\n", 1)[-1].strip() == ""):
            # a preprocessor line (with its continuations): dropped, newlines kept
            j = i
            while True:
                e = text.find("\n", j)
                if e < 0:
                    e = n
                    break
                if text[e - 1] != "\\":
                    break
                j = e + 1
            out.append("\n" * text.count("\n", i, e))
            i = e
        elif text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append("\n" * text.count("\n", i, j))
            i = j
        elif c == "R" and text.startswith('R"', i) and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            m = re.match(r'R"([^(\s]{0,16})\(', text[i:])
            if not m:
                out.append(c)
                i += 1
                continue
            end = ")" + m.group(1) + '"'
            j = text.find(end, i + m.end())
            j = n if j < 0 else j + len(end)
            out.append('""' + "\n" * text.count("\n", i, j))
            i = j
        elif c in "\"'":
            # A digit separator (1'000) is not a character literal.
            if c == "'" and i > 0 and text[i - 1].isalnum() and i + 1 < n and text[i + 1].isalnum():
                out.append(c)
                i += 1
                continue
            j = i + 1
            while j < n and text[j] != c:
                j += 2 if text[j] == "\\" else 1
            j = min(j + 1, n)
            out.append(c + c + "\n" * text.count("\n", i, j))
            i = j
        else:
            out.append(c)
            i += 1
    return "".join(out)


def functions(text):
    """(name, first line, last line) of each function body in C++ source text."""
    code = strip_code(text)
    starts = [0] + [k + 1 for k, ch in enumerate(code) if ch == "\n"]

    def line_at(off):
        return bisect.bisect_right(starts, off)

    found = []
    stack = []  # open blocks: (kind, name, first line); kind 'scope', 'function', 'init' or 'other'
    head_start = 0
    for k, ch in enumerate(code):
        if ch == "{":
            head = code[head_start:k]
            h = _drop_template_heads(" ".join(head.split()))
            kind = "other"
            if not stack_in_function(stack):
                if NON_FUNCTION_HEAD.search(h) or h.startswith("extern"):
                    kind = "scope"
                elif MEMBER_INIT.search(h) and _top_level_colon(h) is not None:
                    kind = "init"  # a member's brace initialiser in a constructor's list
                elif "(" in h and ")" in h and not CONTROL.match(h):
                    kind = "function"
            if kind == "function":
                paren = _parameter_paren(h)
                m = NAME.search(h[:paren]) if paren is not None else None
                name = m.group(1) if m else "?"
                lead = len(head) - len(head.lstrip())
                # the name's offset in `code`: find it again in the raw head
                off = head.find(name, lead) if m else lead
                stack.append(("function", name, line_at(head_start + max(off, lead))))
            else:
                stack.append((kind, None, None))
            if kind != "init":
                head_start = k + 1
        elif ch == "}":
            kind = None
            if stack:
                kind, name, first = stack.pop()
                if kind == "function":
                    found.append((name, first, line_at(k)))
            if kind != "init":
                head_start = k + 1
        elif ch == ";":
            if not (stack and stack[-1][0] == "init"):
                head_start = k + 1
        elif ch == ":" and not stack_in_function(stack):
            if code[head_start:k].strip() in ("public", "private", "protected"):
                head_start = k + 1  # an access specifier, not part of the next head
    return found


def stack_in_function(stack):
    return any(kind == "function" for kind, _, _ in stack)


def _drop_template_heads(h):
    """h without its `template <...>` parameter lists (their `class T` is not a class)."""
    while True:
        m = re.search(r"\btemplate\s*<", h)
        if not m:
            return h
        depth, q = 0, m.end() - 1
        while q < len(h):
            depth += {"<": 1, ">": -1}.get(h[q], 0)
            if depth == 0:
                break
            q += 1
        h = h[:m.start()] + h[q + 1:]


def _top_level_colon(h):
    """Offset of the first ':' outside brackets that is not part of '::', or None."""
    depth = 0
    for q, c in enumerate(h):
        if c in "(<[{":
            depth += 1
        elif c in ")>]}":
            depth -= 1
        elif c == ":" and depth == 0:
            prev = h[q - 1] if q else ""
            nxt = h[q + 1] if q + 1 < len(h) else ""
            if prev != ":" and nxt != ":":
                return q
    return None


def _parameter_paren(h):
    """Offset of the '(' that opens the parameter list in a function head, or None.

    For a constructor with an initialiser list (`A::A(int x) : b_(x), c_{y}`) it is the list before
    the top-level ':'; otherwise the first top-level '(' after the name."""
    colon = _top_level_colon(h)
    scope = h if colon is None else h[:colon]
    depth = 0
    for q, c in enumerate(scope):
        if c == "(" and depth == 0:
            if re.search(r"\boperator\s*$", scope[:q]) and scope[q:q + 2] == "()":
                continue  # operator()'s own parentheses, not the parameter list
            return q
        if c in "<[":
            depth += 1
        elif c in ">]":
            depth -= 1
    return None


def scan(paths):
    rows = []
    for root in paths:
        files = [root] if os.path.isfile(root) else [
            os.path.join(d, f) for d, _, fs in os.walk(root) for f in fs if f.endswith((".h", ".cc"))]
        for path in sorted(files):
            try:
                with open(path, encoding="utf-8", errors="replace") as fh:
                    text = fh.read()
            except OSError as e:
                print(f"function_lengths: {path}: {e.strerror}", file=sys.stderr)
                continue
            for name, first, last in functions(text):
                rows.append((last - first + 1, path, first, name))
    rows.sort(key=lambda r: (-r[0], r[1], r[2]))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 epilog="Default paths: lib cli deploy trainers (tests aside).")
    ap.add_argument("paths", nargs="*")
    ap.add_argument("--limit", type=int, default=150, help="report functions longer than this (default 150)")
    ap.add_argument("--top", type=int, default=25, help="how many of the longest to list (default 25)")
    ap.add_argument("--fail", action="store_true", help="exit 1 when a function is over the limit")
    a = ap.parse_args(argv)
    if a.limit < 1 or a.top < 0:
        ap.error("--limit must be >= 1 and --top >= 0")
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    paths = a.paths or [os.path.join(here, d) for d in ("lib", "cli", "deploy", "trainers")]
    for p in paths:
        if not os.path.exists(p):
            print(f"function_lengths: {p}: no such file or folder", file=sys.stderr)
            return 2
    rows = scan(paths)
    over = [r for r in rows if r[0] > a.limit]
    rel = lambda p: os.path.relpath(p, here) if p.startswith(here) else p
    print(f"{len(rows)} functions; {len(over)} over {a.limit} lines; "
          f"{sum(1 for r in rows if r[0] > 100)} over 100")
    for n, path, first, name in rows[:max(a.top, len(over))]:
        mark = "  OVER" if n > a.limit else ""
        print(f"{n:5d}  {rel(path)}:{first}  {name}{mark}")
    return 1 if a.fail and over else 0


if __name__ == "__main__":
    sys.exit(main())
