# API tokens, one "role name token" a line (roles: robot, operator, admin).
#
# The values below are placeholders, and oliviad refuses to start with them ("the token
# of 'ops' is a placeholder"): applying this file as it is serves no known token.
# Generate real ones (docker/README.md, "Tokens"), e.g. `openssl rand -hex 32` or
# `head -c 32 /dev/urandom | base64` per token, and either replace the two lines below
# with them, or create the Secret from a file and drop `- secret.yaml` from
# kustomization.yaml (else `kubectl apply -k` puts the placeholders back):
#   printf 'admin ops %s\nrobot fleet %s\n' "$(openssl rand -hex 32)" "$(openssl rand -hex 32)" > tokens.txt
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
    admin ops olv_REPLACE_WITH_openssl_rand_hex_32_00000000
    robot fleet olv_REPLACE_WITH_openssl_rand_hex_32_11111111
