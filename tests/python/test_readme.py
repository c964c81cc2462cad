"""The README's Python example runs as written, from the checkout."""
import os
import re
import subprocess
import sys
import unittest

SOURCE = os.environ["CODIFF_SOURCE_DIR"]


class ReadmeTest(unittest.TestCase):
    def test_the_from_python_example_runs_as_written(self):
        with open(os.path.join(SOURCE, "README.md")) as f:
            readme = f.read()
        section = readme[readme.index("## From Python"):]
        code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
        run = subprocess.run([sys.executable, "-c", code], cwd=SOURCE, capture_output=True,
                             text=True)
        self.assertEqual(run.returncode, 0, run.stderr)
        self.assertRegex(run.stdout, r"(?m)^4 \d+ points, \d+ actors$")  # the fifth tick
        self.assertRegex(run.stdout, r"(?m)^mine ")  # the method's rows in the table
        self.assertIn("late", run.stdout)


if __name__ == "__main__":
    unittest.main()
