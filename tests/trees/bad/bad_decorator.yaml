afi_tree: 1
tree:
  sequence:
    children:
      - rate_limit:
          period_ticks: 2
          rate_hz: 5.0
          child: {behaviour: CountTicks}
      - retry:
          num_failures: 2
          children:
            - behaviour: CountTicks
      - timeout:
          child: {behaviour: CountTicks}
