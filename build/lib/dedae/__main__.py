from dedae.cli import main

raise SystemExit(main())
