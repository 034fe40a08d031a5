from fm2plan.cli import main

main()
