#!/usr/bin/env python3
"""Checks that no function runs past 80 lines without a stated reason.

    ci/check-function-length.py [SOURCE_DIR]      check base/ engine/ storage/ convert/
                                                  server/ client/ (default: this repository)
    ci/check-function-length.py --list [SOURCE_DIR]   every function over the limit, allowed or not
    ci/check-function-length.py --self-test       plant functions in a scratch tree and check
                                                  that the checker fails and passes on them

A function's length counts its lines from the first line of its signature to its
closing brace (lambdas and local classes count towards the function holding
them). A function over LIMIT lines passes only if
  - it is a kernel in KERNELS below (file and name, with the reason),
  - its split waits for another change to its file (PENDING below, with the reason), or
  - its first comment (the comment block just above its signature, or the first
    comment inside its body) starts with "Over 80 lines:" and says why.
Exit 1 and one line per other function over the limit ("file:line: name (N lines)").

The scan is lexical, not a compiler's: comments, strings and preprocessor lines
are blanked, then braces are matched; a brace at namespace or class scope opens
a function when its head (the text since the previous ';', '{' or '}') ends in a
parameter list, qualifiers or a constructor's initialiser list and has no '='
outside parentheses (a table's initialiser is data, not a function).
"""

import os
import re
import shutil
import subprocess
import sys
import tempfile

LIMIT = 80
ROOMS = ("base", "engine", "storage", "convert", "server", "client")
MARKER = "Over 80 lines:"

# Functions known to be too long whose split waits for another change to the
# same file to land: (file, function) -> why. Listed by --list; a new entry
# needs a reason, and the entry goes once the function is split.
PENDING = {
}

# Kernels: (file, function) -> why it stays one body.
KERNELS = {
    ("engine/simulation.cc", "Simulation::PairForces"):
        "the pair stage's detection, gather, contact law and scatter in one template "
        "instantiated per law combination, so the compiler vectorises and inlines across it",
    ("engine/simulation.cc", "Simulation::WallForces"):
        "the wall stage's candidate walk and contact law over whole blocks in one template, "
        "per law combination, for the same vectorisation",
}

KEYWORD_HEADS = ("if", "for", "while", "switch", "catch", "return", "sizeof", "decltype",
                 "alignas", "alignof", "noexcept", "static_assert", "requires")


def blank(text):
    """Returns text with comments, string and char literals and preprocessor lines
    replaced by spaces (newlines kept), and the list of comments as (start, end, text)."""
    out = list(text)
    comments = []
    i, n = 0, len(text)
    line_start = True

    def wipe(a, b):
        for k in range(a, b):
            if out[k] != "\n":
                out[k] = " "

    while i < n:
        c = text[i]
        if line_start and c == "#":
            j = i
            while j < n:
                if text[j] == "\n" and text[j - 1] != "\\":
                    break
                j += 1
            wipe(i, j)
            i = j
            continue
        if c == "\n":
            line_start = True
            i += 1
            continue
        if not c.isspace():
            line_start = False
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            comments.append((i, j, text[i:j]))
            wipe(i, j)
            i = j
            continue
        if text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            comments.append((i, j, text[i:j]))
            wipe(i, j)
            i = j
            continue
        m = re.match(r'(?:u8|u|U|L)?R"([^(\s]*)\(', text[i:i + 40])
        if m and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            end = text.find(")" + m.group(1) + '"', i + m.end())
            end = n if end < 0 else end + len(m.group(1)) + 2
            wipe(i, end)
            i = end
            continue
        if c == '"' or (c == "'" and not (i > 0 and text[i - 1].isalnum())):
            j = i + 1
            while j < n and text[j] != c:
                j += 2 if text[j] == "\\" else 1
            wipe(i, j + 1)
            i = j + 1
            continue
        i += 1
    return "".join(out), comments


def top_level_equals(head):
    depth = 0
    for k, ch in enumerate(head):
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth -= 1
        elif ch == "=" and depth == 0:
            before = head[max(0, k - 8):k]
            after = head[k + 1:k + 2]
            if re.search(r"operator\s*[=!<>+\-*/%&|^]*$", before) or after == "=" or \
                    head[k - 1:k] in ("=", "!", "<", ">"):
                continue
            return True
    return False


def function_name(head):
    """The name before the head's parameter list, or None if the head is no function."""
    head = re.sub(r"^\s*(public|private|protected)\s*:", " ", head)
    depth = 0
    for m in re.finditer(r"[()]", head):
        if m.group() == "(":
            if depth == 0:
                before = head[:m.start()].rstrip()
                name = re.search(r"((?:\w+\s*::\s*)*(?:operator\s*(?:\(\)|[^\w\s(]+|\s\w[\w:<>]*)"
                                 r"|~?[A-Za-z_]\w*))$", before)
                if name:
                    ident = name.group(1).strip()
                    last = re.split(r"::", ident)[-1].strip()
                    if last not in KEYWORD_HEADS and not last.startswith("ABSL_") and \
                            not last.startswith("__attribute__"):
                        return re.sub(r"\s+", "", ident) if not ident.startswith("operator") \
                            else ident
            depth += 1
        else:
            depth -= 1
    return None


def is_function_head(head):
    h = head.strip()
    if not h or top_level_equals(h):
        return False
    if re.match(r"^(template\s*<.*>\s*)?(namespace|class|struct|union|enum)\b", h, re.S):
        return False
    if re.match(r"^extern\s*$", h):
        return False
    # The head ends at its parameter list, with optional qualifiers, a trailing
    # return type or a constructor's initialiser list.
    return ")" in h and function_name(h) is not None


def scopes_of(head):
    h = head.strip()
    if re.match(r"^(inline\s+)?namespace\b", h) or re.match(r"^extern\s*$", h):
        return "namespace"
    if re.match(r"^(template\s*<.*>\s*)?(class|struct|union)\b", h, re.S) and "(" not in h.split("{")[0]:
        return "class"
    return None


def functions(text):
    """Yields (start_line, end_line, name, head_pos, body_pos, end_pos) for each function."""
    code, _ = blank(text)
    line_of = []
    line = 1
    for ch in code:
        line_of.append(line)
        if ch == "\n":
            line += 1
    stack = []  # entries: "namespace", "class", "other", "init", ("function", ...)
    head_start = 0
    i, n = 0, len(code)
    while i < n:
        ch = code[i]
        if stack and isinstance(stack[-1], tuple):
            # Inside a function: match braces only.
            if ch == "{":
                stack[-1] = (stack[-1][0], stack[-1][1] + 1) + stack[-1][2:]
            elif ch == "}":
                kind, depth, name, hs, bs = stack[-1]
                if depth == 0:
                    stack.pop()
                    start = hs + len(code[hs:bs]) - len(code[hs:bs].lstrip())
                    head_txt = code[start:bs]
                    m = re.match(r"\s*(public|private|protected)\s*:\s*", head_txt)
                    if m:
                        start += m.end()
                    yield line_of[start], line_of[i], name, start, bs, i
                    head_start = i + 1
                else:
                    stack[-1] = (kind, depth - 1, name, hs, bs)
            i += 1
            continue
        if ch == ";":
            head_start = i + 1
        elif ch == "{":
            head = code[head_start:i]
            kind = scopes_of(head)
            if kind:
                stack.append(kind)
                head_start = i + 1
            elif re.search(r"\)\s*(noexcept\s*)?:(?!:)", head) and re.search(r"[\w>]\s*$", head):
                # A member initialised with braces in a constructor's initialiser list.
                stack.append("init")
            elif is_function_head(head):
                stack.append(("function", 0, function_name(head), head_start, i))
            else:
                stack.append("other")
                head_start = i + 1
        elif ch == "}":
            if stack:
                kind = stack.pop()
                if kind != "init":
                    head_start = i + 1
            else:
                head_start = i + 1
        i += 1


def reason_stated(text, comments, head_pos, body_pos, end_pos):
    """True if the comment block just above the signature, or the first comment in the
    body, starts with MARKER."""
    above = [c for c in comments if c[1] <= head_pos]
    if above:
        gap = text[above[-1][1]:head_pos]
        if gap.strip() == "":
            # Walk the contiguous block of comments upwards to its first line.
            k = len(above) - 1
            while k > 0 and text[above[k - 1][1]:above[k][0]].strip() == "":
                k -= 1
            if above[k][2].lstrip("/* ").startswith(MARKER):
                return True
    inside = [c for c in comments if body_pos < c[0] < end_pos]
    return bool(inside) and inside[0][2].lstrip("/* ").startswith(MARKER)


def scan(root):
    """Returns [(path, line, name, length, allowed_by)] for every function over LIMIT."""
    found = []
    for room in ROOMS:
        top = os.path.join(root, room)
        for dirpath, dirs, files in os.walk(top):
            dirs.sort()
            for f in sorted(files):
                if not f.endswith((".cc", ".h")):
                    continue
                path = os.path.join(dirpath, f)
                rel = os.path.relpath(path, root)
                with open(path, encoding="utf-8", errors="replace") as fh:
                    text = fh.read()
                _, comments = blank(text)
                for start, end, name, hp, bp, ep in functions(text):
                    length = end - start + 1
                    if length <= LIMIT:
                        continue
                    why = None
                    if (rel, name) in KERNELS:
                        why = "kernel"
                    elif (rel, name) in PENDING:
                        why = "pending split"
                    elif reason_stated(text, comments, hp, bp, ep):
                        why = "reason stated"
                    found.append((rel, start, name, length, why))
    return found


def check(root, list_all):
    bad = 0
    found = scan(root)
    for rel, line, name, length, why in found:
        if why and not list_all:
            continue
        print("%s:%d: %s (%d lines)%s" % (rel, line, name, length,
                                          " [%s]" % why if why else ""))
        if not why:
            bad = 1
    # An entry of KERNELS or PENDING that names no long function is stale: it goes.
    long_ones = {(rel, name) for rel, _, name, _, _ in found}
    if os.path.isfile(os.path.join(root, "engine", "simulation.cc")):  # the real tree
        for table, what in ((KERNELS, "KERNELS"), (PENDING, "PENDING")):
            for rel, name in sorted(set(table) - long_ones):
                print("%s: %s is in %s but not over %d lines (remove the entry)" %
                      (rel, name, what, LIMIT))
                bad = 1
    if not bad:
        print("check-function-length: no function over %d lines without a stated reason" % LIMIT)
    else:
        print("check-function-length: the functions above run past %d lines; split them by "
              "their phases, or state why in a first comment starting \"%s\"" % (LIMIT, MARKER))
    return bad


def self_test():
    """Plants functions in a scratch tree and checks the checker's verdict on each."""
    me = os.path.abspath(__file__)
    body = "".join("  x += %d;\n" % k for k in range(LIMIT))
    cases = [
        # (what, source, expect failure)
        ("a short function", "int F(int x) {\n  return x;\n}\n", False),
        ("a long function", "int F(int x) {\n%s  return x;\n}\n" % body, True),
        ("a long member function with qualifiers",
         "class A {\n public:\n  int F(int x) const override {\n%s    return x;\n  }\n};\n" % body,
         True),
        ("a long constructor with a braced initialiser",
         "A::A(int x) : a_{x}, b_(x) {\n%s}\n" % body, True),
        ("a long function with its reason stated above",
         "// %s one pass the compiler vectorises.\nint F(int x) {\n%s  return x;\n}\n"
         % (MARKER, body), False),
        ("a long function with its reason stated first in the body",
         "int F(int x) {\n  // %s one pass.\n%s  return x;\n}\n" % (MARKER, body), False),
        ("a long table (data, not a function)",
         "const int kTable[] = {\n%s};\n" % "".join("  %d,\n" % k for k in range(2 * LIMIT)),
         False),
        ("a long function inside a namespace, braces in strings and comments",
         "namespace a {\nnamespace {\nint F(int x) {\n  const char* s = \"}}\";  // }\n%s"
         "  return x;\n}\n}  // namespace\n}  // namespace a\n" % body, True),
    ]
    failures = 0
    for what, source, expect_fail in cases:
        tmp = tempfile.mkdtemp(prefix="check-function-length.")
        try:
            os.makedirs(os.path.join(tmp, "server"))
            with open(os.path.join(tmp, "server", "planted.cc"), "w") as fh:
                fh.write(source)
            rc = subprocess.run([sys.executable, me, tmp], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT).returncode
        finally:
            shutil.rmtree(tmp)
        ok = (rc == 1) if expect_fail else (rc == 0)
        print("%s: %s (%s)" % ("ok" if ok else "WRONG", what,
                               "fails" if rc == 1 else "passes" if rc == 0 else "exit %d" % rc))
        failures += 0 if ok else 1
    if failures:
        print("check-function-length self-test: %d wrong verdicts" % failures)
        return 1
    print("check-function-length self-test: every planted case gets its verdict")
    return 0


def main(argv):
    if argv[1:2] == ["--self-test"]:
        return self_test()
    list_all = argv[1:2] == ["--list"]
    rest = argv[2:] if list_all else argv[1:]
    root = rest[0] if rest else os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    return check(root, list_all)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
