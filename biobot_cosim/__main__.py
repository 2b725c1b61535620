"""``python -m biobot_cosim``: the ``biobot-cosim`` command."""

from .cli import console_main

console_main()
