"""The reproductions of the papers and the documented design problems."""

from . import design, reproduce
