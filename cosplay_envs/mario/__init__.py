"""Super Mario Bros: RAM decoding, features and views, scenarios and the Gymnasium adapter.

Importing this package loads nothing of the ``mario`` extra; :mod:`.env` does.
"""
