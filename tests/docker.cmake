# Container files: the Kubernetes manifests, compose.yaml, the Dockerfile and
# .dockerignore are parsed and checked against each other (python3-yaml). The image
# itself is built and run by docker/smoke.sh, by hand: it needs a container engine.
add_test(NAME docker.manifests
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/docker/check_manifests.py ${CMAKE_SOURCE_DIR})
add_test(NAME docker.manifests.self_test
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/docker/check_manifests.py ${CMAKE_SOURCE_DIR} --self-test)
set_tests_properties(docker.manifests docker.manifests.self_test PROPERTIES TIMEOUT 60 LABELS docker)
