"""The shipped configs, installed as the package data ``jaxbody.configs`` (see ``pyproject.toml``).

``jaxbody train --config NAME`` takes a name of one of these (``default``,
``quick``, ``spring``) or the path of a config file of your own.
"""
