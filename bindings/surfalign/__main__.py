"""`python -m surfalign` is the `surfalign` command."""

from .cli import main

raise SystemExit(main())
