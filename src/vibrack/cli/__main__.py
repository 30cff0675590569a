from vibrack.cli import main

main()
