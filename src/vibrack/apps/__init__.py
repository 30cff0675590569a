"""The main jobs behind the commands: ``estimate`` (a real camera's video to angles),
``demo`` (simulate, estimate, place rods, report) and ``bench`` (end-to-end speed
against Ultralytics).  Each composes the stages; the typer commands in ``vibrack.cli``
only parse options and call these."""
