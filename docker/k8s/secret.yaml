# API tokens, one "role name token" a line (roles: robot, operator, admin). Replace
# the placeholders before applying, or create it from a file:
#   kubectl create secret generic olivia-tokens --from-file=tokens=./tokens.txt
apiVersion: v1
kind: Secret
metadata:
  name: olivia-tokens
  labels: {app.kubernetes.io/name: oliviad}
type: Opaque
stringData:
  tokens: |
    # role name token
    admin ops olv_REPLACE_WITH_40_HEX_DIGITS_0000000000000
    robot fleet olv_REPLACE_WITH_40_HEX_DIGITS_1111111111111
