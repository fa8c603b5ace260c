"""The teaching studio: ``gxprob studio --kb my-kb.sqlite``, a local web page (viser) where a
person looks at the knowledge base's objects, plans, runs trials and teaches.

:mod:`gxprob.studio.handlers` holds the actions (plain functions of the knowledge base),
:mod:`gxprob.studio.trial` the PyBullet trial, :mod:`gxprob.studio.app` the page.
"""

from gxprob.studio.handlers import Reply

__all__ = ["Reply"]
