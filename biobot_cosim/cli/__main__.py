"""``python -m biobot_cosim.cli``: the ``biobot-cosim`` command."""

from . import console_main

console_main()
