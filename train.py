"""``python train.py``: train PPO in a checkout; the same command as ``freepiston-train``.

The code is freepistonstart/train.py, so that an installed wheel has it too. Run, this file calls
its ``main``; imported (``import train``, as the tests do), it is that module itself.
"""

import sys

from freepistonstart import train as _train

if __name__ == "__main__":
    sys.exit(_train.main())
else:
    sys.modules[__name__] = _train
