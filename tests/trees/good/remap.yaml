afi_tree: 1
tree:
  sequence:
    name: Wire
    children:
      - behaviour: WriteValue
        name: Writer
        params: {value: 4.5}
        remap: {out: /test/wire}
      - behaviour: ReadValue
        name: Reader
        remap: {inp: /test/wire}
      - behaviour: ReadValue
        name: Unwired
