"""``python evaluate.py``: compare the starters in a checkout; the same command as
``freepiston-evaluate``.

The code is freepistonstart/evaluate.py, so that an installed wheel has it too. Run, this file
calls its ``main``; imported (``import evaluate``, as the tests do), it is that module itself.
"""

import sys

from freepistonstart import evaluate as _evaluate

if __name__ == "__main__":
    sys.exit(_evaluate.main())
else:
    sys.modules[__name__] = _evaluate
