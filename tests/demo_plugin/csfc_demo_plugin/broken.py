"""A plugin module that fails to import (the registry must skip it)."""

raise ImportError("this demo plugin is broken on purpose")
