afi_tree: 1
tree:
  parallel:
    policy: success_on_selected
    selected: [Watch, Drvie]
    children:
      - {behaviour: CountTicks, name: Watch}
      - {behaviour: CountTicks, name: Drive}
