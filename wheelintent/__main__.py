from wheelintent.cli import main

raise SystemExit(main())
