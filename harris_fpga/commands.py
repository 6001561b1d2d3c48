"""Finding a command on ``PATH`` or beside the running interpreter.

A virtual environment's commands live in its scripts folder, which is on ``PATH`` only while the
environment is activated; IDEs, cron jobs and scripts often run ``venv/bin/python`` without
activating it. So commands the pip packages install (the YoWASP tools, rerun's viewer) are
looked up in the running interpreter's scripts folder as well as on ``PATH``, and run by their
full path.
"""

import os
import shutil
import sys
import sysconfig

__all__ = ["find_command"]


def _search_path(environ):
    """``PATH``, then the scripts folders of the running interpreter."""
    folders = [environ.get("PATH", os.defpath)]
    for folder in (sysconfig.get_path("scripts"), os.path.dirname(sys.executable)):
        if folder and folder not in folders:
            folders.append(folder)
    return os.pathsep.join(folders)


def find_command(name, environ=os.environ):
    """The full path of command ``name`` on ``PATH`` or beside the running interpreter, or None."""
    return shutil.which(name, path=_search_path(environ))
