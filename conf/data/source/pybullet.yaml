_target_: topomesh.data.corpus.PyBulletSource
root: null       # null: the installed pybullet wheel's pybullet_data/random_urdfs (pip install 'topomesh[pybullet]')
limit: ${data.limit}
