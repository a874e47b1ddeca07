from .propagation import main

raise SystemExit(main())
