#!/usr/bin/env python3
"""scripts/function_lengths.py on C++ whose function lengths are known by construction."""
import os
import subprocess
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
import function_lengths as fl  # noqa: E402

SOURCE = r'''#include <vector>
#define BRACE_MACRO(x) { x; \
  }
namespace dq {
namespace {
const char* kText = "a { brace } in a string";
const char* kRaw = R"js(function f() { return "}"; })js";
int table[] = {1, 2, 3};
}  // namespace

enum class Mode { kA, kB };

struct Point : Base {
  int x{0};
 public:
  Point(int a, int b) : Base(a), x{b}, y_(b) {
    // a comment with { braces
    x += a;
  }
  int get() const { return x; }
  bool operator()(int v) const {
    auto f = [&](int w) {
      return w > v;
    };
    return f(x);
  }
};

template <class T>
std::vector<T> make(int n,
                    T v) {
  std::vector<T> out;
  for (int i = 0; i < n; ++i) {
    if (i % 2) { out.push_back(v); }
  }
  char c = '{';
  int big = 1'000;
  return out;
}

void Point::reset() noexcept {
  x = 0;
}
}  // namespace dq
'''

EXPECT = {  # name: (first line, length)
    "Point": (16, 4),
    "get": (20, 1),
    "operator()": (21, 6),
    "make": (30, 10),
    "Point::reset": (41, 3),
}


class FunctionLengths(unittest.TestCase):
    def test_known_lengths(self):
        got = {name: (first, last - first + 1) for name, first, last in fl.functions(SOURCE)}
        self.assertEqual(got, EXPECT)

    def test_cli_reports_and_fails_over_the_limit(self):
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "a.cc")
            with open(path, "w") as f:
                f.write(SOURCE)
            script = os.path.join(ROOT, "scripts", "function_lengths.py")
            r = subprocess.run([sys.executable, script, "--limit", "9", "--top", "2", path],
                               capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertIn("5 functions; 1 over 9 lines", r.stdout)
            self.assertIn("   10  ", r.stdout)
            self.assertIn("make  OVER", r.stdout)
            r = subprocess.run([sys.executable, script, "--limit", "9", "--fail", path],
                               capture_output=True, text=True)
            self.assertEqual(r.returncode, 1)
            r = subprocess.run([sys.executable, script, os.path.join(d, "missing")], capture_output=True, text=True)
            self.assertEqual(r.returncode, 2)
            self.assertIn("no such file", r.stderr)


if __name__ == "__main__":
    unittest.main()
