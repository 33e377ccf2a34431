from nanopos_cli.cli.app import main

main()
