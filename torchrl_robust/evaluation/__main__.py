"""``python -m torchrl_robust.evaluation <sweep dir>``: rebuild a sweep's summary and plots."""

import sys

from torchrl_robust.evaluation.summarize import main

sys.exit(main())
