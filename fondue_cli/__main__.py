from fondue_cli.cli import main

main()
