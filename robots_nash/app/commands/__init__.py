"""The commands of ``robots-nash``, one module per family: :mod:`.run`, :mod:`.describe` (check,
show), :mod:`.compare`, :mod:`.batch` (sweep, bench) and :mod:`.live` (watch); :mod:`.common`
holds what they share. :mod:`robots_nash.app.cli` builds the parser over them."""
from .batch import cmd_bench, cmd_sweep
from .compare import cmd_compare
from .describe import cmd_check, cmd_show
from .live import cmd_watch
from .run import cmd_run

__all__ = ["cmd_bench", "cmd_check", "cmd_compare", "cmd_run", "cmd_show", "cmd_sweep", "cmd_watch"]
